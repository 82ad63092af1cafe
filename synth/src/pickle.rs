//! Minimal Python pickles for the calibration BLOB columns (`lidar.translation`, ...).
//!
//! Protocol 2: `PROTO 2`, `EMPTY_LIST`, `MARK`, one `BINFLOAT` (big-endian f64) per value,
//! `APPENDS`, `STOP` — what `pickle.dumps([1.0, 2.0], protocol=2)` produces for short lists.

/// Pickle of a flat list of floats.
pub fn pickle_floats(v: &[f64]) -> Vec<u8> {
    let mut out = vec![0x80, 0x02, b']'];
    if !v.is_empty() {
        out.push(b'(');
        for x in v {
            out.push(b'G');
            out.extend_from_slice(&x.to_be_bytes());
        }
        out.push(b'e');
    }
    out.push(b'.');
    out
}

/// Pickle of a list of lists of floats (e.g. a 3×3 intrinsic matrix).
pub fn pickle_matrix(rows: &[Vec<f64>]) -> Vec<u8> {
    let mut out = vec![0x80, 0x02, b']', b'('];
    for r in rows {
        out.push(b']');
        if !r.is_empty() {
            out.push(b'(');
            for x in r {
                out.push(b'G');
                out.extend_from_slice(&x.to_be_bytes());
            }
            out.push(b'e');
        }
    }
    out.extend_from_slice(b"e.");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_python_pickle_bytes() {
        // python3 -c "import pickle;print(pickle.dumps([1.0, -2.5], protocol=2).hex())"
        // gives 80025d7100284 73ff0000000000000 47c004000000000000 652e; CPython adds a memo op
        // (BINPUT 0 = 71 00) after the list, which ours omits (pickle.loads gives the same list).
        let python = "80025d710028473ff000000000000047c004000000000000652e";
        let want = python.replacen("7100", "", 1);
        assert_eq!(hex::encode(pickle_floats(&[1.0, -2.5])), want);
        assert_eq!(hex::encode(pickle_floats(&[])), "80025d2e");
    }
}
