//! Typed access to SQLite cells with errors that name the file, table, row and column.
//!
//! nuPlan tokens are raw BLOBs of any length; a TEXT or INTEGER token is an error. SQLite stores
//! a bound NaN as NULL, so a NULL in a required float column is reported as "NULL or NaN".

use std::path::Path;

use rusqlite::types::ValueRef;

use crate::error::IngestError;

/// Maps a rusqlite error to [`IngestError::Sqlite`] naming the file and table.
pub(crate) fn sqlite_err(path: &Path, table: &str) -> impl Fn(rusqlite::Error) -> IngestError {
    let path = path.to_path_buf();
    let table = table.to_string();
    move |e| IngestError::Sqlite {
        path: path.clone(),
        table: Some(table.clone()),
        message: e.to_string(),
    }
}

/// SQLite storage class name of a value, for messages.
pub(crate) fn type_name(v: ValueRef<'_>) -> &'static str {
    match v {
        ValueRef::Null => "NULL",
        ValueRef::Integer(_) => "INTEGER",
        ValueRef::Real(_) => "REAL",
        ValueRef::Text(_) => "TEXT",
        ValueRef::Blob(_) => "BLOB",
    }
}

/// One row being decoded: knows how to name itself in errors.
///
/// The row is named by its own `token` when that is a BLOB, else by its position in the scan.
pub(crate) struct RowCtx<'a> {
    /// The DB file.
    pub path: &'a Path,
    /// Table the cells come from.
    pub table: &'static str,
    /// The row's own token cell.
    pub key: ValueRef<'a>,
    /// 0-based position of the row in the query result.
    pub ordinal: usize,
}

impl<'a> RowCtx<'a> {
    /// Human-readable row identity: `token 0a0b…` or `#17 in scan order`.
    pub fn label(&self) -> String {
        match self.key {
            ValueRef::Blob(b) => format!("token {}", hex::encode(b)),
            _ => format!("#{} in scan order", self.ordinal),
        }
    }

    /// A [`IngestError::BadValue`] for `field` of this row.
    pub fn bad(&self, field: &str, message: impl Into<String>) -> IngestError {
        IngestError::BadValue {
            path: self.path.to_path_buf(),
            table: self.table.to_string(),
            row: self.label(),
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// A required token (non-NULL BLOB of any length).
    pub fn token<'v>(&self, v: ValueRef<'v>, field: &str) -> Result<&'v [u8], IngestError> {
        match v {
            ValueRef::Blob(b) => Ok(b),
            ValueRef::Null => Err(self.bad(field, "token is NULL")),
            other => Err(self.bad(
                field,
                format!(
                    "token of unexpected type {} (expected BLOB)",
                    type_name(other)
                ),
            )),
        }
    }

    /// A token that may be NULL (foreign keys the format allows to be empty).
    pub fn opt_token<'v>(
        &self,
        v: ValueRef<'v>,
        field: &str,
    ) -> Result<Option<&'v [u8]>, IngestError> {
        match v {
            ValueRef::Null => Ok(None),
            other => self.token(other, field).map(Some),
        }
    }

    /// A required finite float (INTEGER accepted and widened).
    pub fn real(&self, v: ValueRef<'_>, field: &str) -> Result<f64, IngestError> {
        let x = match v {
            ValueRef::Real(x) => x,
            ValueRef::Integer(i) => i as f64,
            ValueRef::Null => {
                return Err(self.bad(field, "NULL or NaN (SQLite stores NaN as NULL)"));
            }
            other => {
                return Err(self.bad(
                    field,
                    format!("unexpected type {} (expected a number)", type_name(other)),
                ));
            }
        };
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.bad(field, format!("non-finite value {x}")))
        }
    }

    /// A required INTEGER.
    pub fn int(&self, v: ValueRef<'_>, field: &str) -> Result<i64, IngestError> {
        match v {
            ValueRef::Integer(i) => Ok(i),
            other => Err(self.bad(
                field,
                format!("unexpected type {} (expected INTEGER)", type_name(other)),
            )),
        }
    }

    /// A TEXT cell that may be NULL.
    pub fn opt_text<'v>(
        &self,
        v: ValueRef<'v>,
        field: &str,
    ) -> Result<Option<&'v str>, IngestError> {
        match v {
            ValueRef::Null => Ok(None),
            ValueRef::Text(t) => std::str::from_utf8(t)
                .map(Some)
                .map_err(|_| self.bad(field, "text is not valid UTF-8")),
            other => Err(self.bad(
                field,
                format!("unexpected type {} (expected TEXT)", type_name(other)),
            )),
        }
    }
}
