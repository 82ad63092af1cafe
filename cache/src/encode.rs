//! Sample ↔ Arrow RecordBatch, one row per sample, with the quantisation of [`crate::schema`].
//!
//! `decode(encode(s)) == quantize_sample(s)`: the delivered values are exactly the stored
//! integers divided by their scale, so encoding a decoded sample reproduces the same bytes.

use std::path::Path;
use std::sync::Arc;

use arrow_array::types::{Float64Type, Int16Type, Int64Type, UInt8Type, UInt16Type, UInt32Type};
use arrow_array::{
    Array, ArrayRef, ArrowPrimitiveType, BooleanArray, FixedSizeListArray, Int16Array, Int64Array,
    PrimitiveArray, RecordBatch, StringArray,
};
use arrow_schema::DataType;
use carp_features::{Sample, SampleId};

use crate::error::{CacheError, Result};
use crate::schema::{
    FUT_SCALES, HEADING_SCALE, Layout, MAX_HEADING_Q, POSE_SCALES, SIZE_SCALES, STATIC_SCALES, col,
    dequantize, item_field, quantize, shard_schema, wrap_angle,
};

fn enc_err(token: &str, column: &str, message: impl Into<String>) -> CacheError {
    CacheError::Encode {
        token: token.to_string(),
        column: column.to_string(),
        message: message.into(),
    }
}

fn check_len<T>(token: &str, column: &str, v: &[T], expected: usize) -> Result<()> {
    if v.len() != expected {
        return Err(enc_err(
            token,
            column,
            format!("has {} values, the layout needs {expected}", v.len()),
        ));
    }
    Ok(())
}

/// A heading as stored: kept when within ±[`MAX_HEADING_Q`] / scale (so that decoded values
/// such as ±3.1416 re-encode to the same integer), otherwise wrapped to (−π, π].
pub fn heading_for_storage(h: f32) -> f32 {
    let lim = MAX_HEADING_Q as f64 / HEADING_SCALE;
    if (h as f64).abs() <= lim {
        h
    } else {
        wrap_angle(h as f64) as f32
    }
}

/// Quantises `v` (channels cycling with `scales`; channel 2 is a heading when `heading2`) to i16.
fn quantize_channels(
    token: &str,
    column: &str,
    v: &[f32],
    scales: &[f64],
    heading2: bool,
    out: &mut Vec<i16>,
) -> Result<()> {
    let c = scales.len();
    for (i, &x) in v.iter().enumerate() {
        let ch = i % c;
        if !x.is_finite() {
            return Err(enc_err(token, column, format!("value {i} is {x}")));
        }
        let x = if heading2 && ch == 2 {
            heading_for_storage(x)
        } else {
            x
        };
        let q = quantize(x, scales[ch]).ok_or_else(|| {
            enc_err(
                token,
                column,
                format!(
                    "value {i} = {x} is outside the i16 range at scale {}",
                    scales[ch]
                ),
            )
        })?;
        out.push(q);
    }
    Ok(())
}

/// Returns the sample as the loader will deliver it (every stored float quantised).
pub fn quantize_sample(s: &Sample, l: &Layout) -> Result<Sample> {
    let tok = s.id.token.as_str();
    let mut q = s.clone();
    let deq = |column: &str, v: &[f32], scales: &[f64], heading2: bool| -> Result<Vec<f32>> {
        let mut ints = Vec::with_capacity(v.len());
        quantize_channels(tok, column, v, scales, heading2, &mut ints)?;
        Ok(ints
            .iter()
            .enumerate()
            .map(|(i, &x)| dequantize(x, scales[i % scales.len()]))
            .collect())
    };
    check_all_lengths(s, l)?;
    q.ego_history = deq(col::EGO_HISTORY, &s.ego_history, &POSE_SCALES, true)?;
    q.ego_future = deq(col::EGO_FUTURE, &s.ego_future, &FUT_SCALES, true)?;
    q.ego_future_eval = deq(col::EGO_FUTURE_EVAL, &s.ego_future_eval, &FUT_SCALES, true)?;
    q.agents_history = deq(col::AGENTS_HISTORY, &s.agents_history, &POSE_SCALES, true)?;
    q.agents_size = deq(col::AGENTS_SIZE, &s.agents_size, &SIZE_SCALES, false)?;
    q.agents_future = deq(col::AGENTS_FUTURE, &s.agents_future, &FUT_SCALES, true)?;
    q.static_objects = deq(col::STATIC_OBJECTS, &s.static_objects, &STATIC_SCALES, true)?;
    q.routes = deq(col::ROUTES, &s.routes, &FUT_SCALES, true)?;
    Ok(q)
}

fn check_all_lengths(s: &Sample, l: &Layout) -> Result<()> {
    let d = &l.dims;
    let t = s.id.token.as_str();
    check_len(t, col::EGO_HISTORY, &s.ego_history, d.h1 * 5)?;
    check_len(t, col::EGO_HISTORY_VALID, &s.ego_history_valid, d.h1)?;
    check_len(t, col::EGO_FUTURE, &s.ego_future, d.t * 3)?;
    check_len(t, col::EGO_FUTURE_VALID, &s.ego_future_valid, d.t)?;
    check_len(t, col::EGO_FUTURE_EVAL, &s.ego_future_eval, d.t10 * 3)?;
    check_len(
        t,
        col::EGO_FUTURE_EVAL_VALID,
        &s.ego_future_eval_valid,
        d.t10,
    )?;
    check_len(t, col::AGENTS_HISTORY, &s.agents_history, d.n * d.h1 * 5)?;
    check_len(
        t,
        col::AGENTS_HISTORY_VALID,
        &s.agents_history_valid,
        d.n * d.h1,
    )?;
    check_len(t, col::AGENTS_SIZE, &s.agents_size, d.n * 2)?;
    check_len(t, col::AGENTS_CATEGORY, &s.agents_category, d.n)?;
    check_len(t, col::AGENTS_FUTURE, &s.agents_future, d.n * d.t * 3)?;
    check_len(
        t,
        col::AGENTS_FUTURE_VALID,
        &s.agents_future_valid,
        d.n * d.t,
    )?;
    check_len(t, col::STATIC_OBJECTS, &s.static_objects, d.s * 5)?;
    check_len(t, col::STATIC_CATEGORY, &s.static_category, d.s)?;
    check_len(t, col::STATIC_VALID, &s.static_valid, d.s)?;
    check_len(t, col::MAP_LANE_IDS, &s.map_lane_ids, d.m)?;
    check_len(
        t,
        col::MAP_LANE_TRAFFIC_LIGHT,
        &s.map_lane_traffic_light,
        d.m,
    )?;
    check_len(t, col::MAP_LANE_ON_ROUTE, &s.map_lane_on_route, d.m)?;
    check_len(t, col::MAP_POLYGON_IDS, &s.map_polygon_ids, d.p)?;
    check_len(t, col::ROUTES, &s.routes, d.l * d.r * 3)?;
    check_len(t, col::ROUTES_POINT_VALID, &s.routes_point_valid, d.l * d.r)?;
    check_len(t, col::ROUTES_VALID, &s.routes_valid, d.l)?;
    check_len(
        t,
        col::ROUTE_ELEMENT_IDS,
        &s.route_element_ids,
        d.l * l.route_elements,
    )?;
    check_len(t, col::KNN_AGENTS, &s.knn_agents, d.t * d.ka)?;
    check_len(t, col::KNN_MAP, &s.knn_map, d.t * d.km)?;
    for (name, v) in [
        (col::MODE_LAT, s.mode_lat),
        (col::MODE_LON, s.mode_lon),
        (col::MODE, s.mode),
    ] {
        if v < i16::MIN as i32 || v > i16::MAX as i32 {
            return Err(enc_err(t, name, format!("{v} does not fit i16")));
        }
    }
    for (i, a) in s.id.anchor.iter().enumerate() {
        if !a.is_finite() {
            return Err(enc_err(t, col::ANCHOR, format!("value {i} is {a}")));
        }
    }
    Ok(())
}

fn prim_list<T: ArrowPrimitiveType>(values: Vec<T::Native>, size: usize) -> ArrayRef {
    let values: PrimitiveArray<T> = PrimitiveArray::from_iter_values(values);
    Arc::new(FixedSizeListArray::new(
        item_field(T::DATA_TYPE),
        size as i32,
        Arc::new(values),
        None,
    ))
}

fn bool_list(values: Vec<bool>, size: usize) -> ArrayRef {
    let values = BooleanArray::from(values);
    Arc::new(FixedSizeListArray::new(
        item_field(DataType::Boolean),
        size as i32,
        Arc::new(values),
        None,
    ))
}

/// Encodes samples (in the given order) into one RecordBatch of the shard schema.
pub fn encode_samples(samples: &[Sample], l: &Layout) -> Result<RecordBatch> {
    let d = &l.dims;
    for s in samples {
        check_all_lengths(s, l)?;
    }
    let strings = |f: fn(&SampleId) -> &str| -> ArrayRef {
        Arc::new(StringArray::from_iter_values(
            samples.iter().map(|s| f(&s.id)),
        ))
    };
    let i16_col = |column: &str,
                   get: fn(&Sample) -> &[f32],
                   scales: &[f64],
                   heading2: bool,
                   size: usize|
     -> Result<ArrayRef> {
        let mut out = Vec::with_capacity(size * samples.len());
        for s in samples {
            quantize_channels(&s.id.token, column, get(s), scales, heading2, &mut out)?;
        }
        Ok(prim_list::<Int16Type>(out, size))
    };
    let bools = |get: fn(&Sample) -> &[bool], size: usize| -> ArrayRef {
        bool_list(
            samples
                .iter()
                .flat_map(|s| get(s).iter().copied())
                .collect(),
            size,
        )
    };
    fn flat<T: Copy>(samples: &[Sample], get: fn(&Sample) -> &[T]) -> Vec<T> {
        samples
            .iter()
            .flat_map(|s| get(s).iter().copied())
            .collect()
    }
    let mode = |get: fn(&Sample) -> i32| -> ArrayRef {
        Arc::new(Int16Array::from_iter_values(
            samples.iter().map(|s| get(s) as i16),
        ))
    };
    let columns: Vec<ArrayRef> = vec![
        strings(|id| &id.token),
        strings(|id| &id.log_name),
        strings(|id| &id.location),
        strings(|id| &id.scenario_type),
        Arc::new(Int64Array::from_iter_values(
            samples.iter().map(|s| s.id.timestamp_us),
        )),
        prim_list::<Float64Type>(samples.iter().flat_map(|s| s.id.anchor).collect(), 3),
        i16_col(
            col::EGO_HISTORY,
            |s| &s.ego_history,
            &POSE_SCALES,
            true,
            d.h1 * 5,
        )?,
        bools(|s| &s.ego_history_valid, d.h1),
        i16_col(
            col::EGO_FUTURE,
            |s| &s.ego_future,
            &FUT_SCALES,
            true,
            d.t * 3,
        )?,
        bools(|s| &s.ego_future_valid, d.t),
        i16_col(
            col::EGO_FUTURE_EVAL,
            |s| &s.ego_future_eval,
            &FUT_SCALES,
            true,
            d.t10 * 3,
        )?,
        bools(|s| &s.ego_future_eval_valid, d.t10),
        i16_col(
            col::AGENTS_HISTORY,
            |s| &s.agents_history,
            &POSE_SCALES,
            true,
            d.n * d.h1 * 5,
        )?,
        bools(|s| &s.agents_history_valid, d.n * d.h1),
        i16_col(
            col::AGENTS_SIZE,
            |s| &s.agents_size,
            &SIZE_SCALES,
            false,
            d.n * 2,
        )?,
        prim_list::<UInt8Type>(flat(samples, |s| &s.agents_category), d.n),
        i16_col(
            col::AGENTS_FUTURE,
            |s| &s.agents_future,
            &FUT_SCALES,
            true,
            d.n * d.t * 3,
        )?,
        bools(|s| &s.agents_future_valid, d.n * d.t),
        i16_col(
            col::STATIC_OBJECTS,
            |s| &s.static_objects,
            &STATIC_SCALES,
            true,
            d.s * 5,
        )?,
        prim_list::<UInt8Type>(flat(samples, |s| &s.static_category), d.s),
        bools(|s| &s.static_valid, d.s),
        prim_list::<UInt32Type>(flat(samples, |s| &s.map_lane_ids), d.m),
        prim_list::<UInt8Type>(flat(samples, |s| &s.map_lane_traffic_light), d.m),
        bools(|s| &s.map_lane_on_route, d.m),
        prim_list::<UInt32Type>(flat(samples, |s| &s.map_polygon_ids), d.p),
        i16_col(col::ROUTES, |s| &s.routes, &FUT_SCALES, true, d.l * d.r * 3)?,
        bools(|s| &s.routes_point_valid, d.l * d.r),
        bools(|s| &s.routes_valid, d.l),
        prim_list::<UInt32Type>(
            flat(samples, |s| &s.route_element_ids),
            d.l * l.route_elements,
        ),
        mode(|s| s.mode_lat),
        mode(|s| s.mode_lon),
        mode(|s| s.mode),
        prim_list::<UInt16Type>(flat(samples, |s| &s.knn_agents), d.t * d.ka),
        prim_list::<UInt16Type>(flat(samples, |s| &s.knn_map), d.t * d.km),
    ];
    RecordBatch::try_new(Arc::new(shard_schema(l)), columns)
        .map_err(|e| CacheError::arrow("<in-memory batch>", e))
}

/// Typed access to the columns of a decoded shard batch, with errors naming file and column.
pub struct Columns<'a> {
    batch: &'a RecordBatch,
    path: &'a Path,
}

impl<'a> Columns<'a> {
    /// Wraps a batch read from `path`.
    pub fn new(batch: &'a RecordBatch, path: &'a Path) -> Self {
        Self { batch, path }
    }

    fn err(&self, row: usize, column: &str, message: impl Into<String>) -> CacheError {
        CacheError::Decode {
            path: self.path.to_path_buf(),
            row,
            column: column.to_string(),
            message: message.into(),
        }
    }

    fn column(&self, name: &str) -> Result<&'a ArrayRef> {
        self.batch
            .column_by_name(name)
            .ok_or_else(|| self.err(0, name, "column missing"))
    }

    /// A fixed-size list column of primitives: (values, list size).
    pub fn list<T: ArrowPrimitiveType>(
        &self,
        name: &str,
        size: usize,
    ) -> Result<(&'a [T::Native], usize)> {
        let c = self.column(name)?;
        let l = c
            .as_any()
            .downcast_ref::<FixedSizeListArray>()
            .ok_or_else(|| {
                self.err(
                    0,
                    name,
                    format!("expected a fixed-size list, found {}", c.data_type()),
                )
            })?;
        if l.value_length() as usize != size {
            return Err(self.err(
                0,
                name,
                format!(
                    "list size {} differs from the layout's {size}",
                    l.value_length()
                ),
            ));
        }
        let v = l
            .values()
            .as_any()
            .downcast_ref::<PrimitiveArray<T>>()
            .ok_or_else(|| self.err(0, name, format!("unexpected item type {}", l.value_type())))?;
        let start = l.value_offset_at(0);
        let vals = &v.values()[start.min(v.len())..];
        if vals.len() < size * self.batch.num_rows() {
            return Err(self.err(0, name, "fewer values than rows × list size"));
        }
        Ok((&vals[..size * self.batch.num_rows()], size))
    }

    /// A fixed-size list column of booleans, expanded to `Vec<bool>`.
    pub fn bools(&self, name: &str, size: usize) -> Result<Vec<bool>> {
        let c = self.column(name)?;
        let l = c
            .as_any()
            .downcast_ref::<FixedSizeListArray>()
            .ok_or_else(|| self.err(0, name, "expected a fixed-size list"))?;
        if l.value_length() as usize != size {
            return Err(self.err(
                0,
                name,
                format!("list size {} differs from {size}", l.value_length()),
            ));
        }
        let v = l
            .values()
            .as_any()
            .downcast_ref::<BooleanArray>()
            .ok_or_else(|| self.err(0, name, "unexpected item type"))?;
        let start = l.value_offset_at(0);
        let n = size * self.batch.num_rows();
        if v.len() < start + n {
            return Err(self.err(0, name, "fewer values than rows × list size"));
        }
        Ok((start..start + n).map(|i| v.value(i)).collect())
    }

    /// A plain primitive column.
    pub fn prim<T: ArrowPrimitiveType>(&self, name: &str) -> Result<&'a [T::Native]> {
        let c = self.column(name)?;
        let a = c
            .as_any()
            .downcast_ref::<PrimitiveArray<T>>()
            .ok_or_else(|| self.err(0, name, format!("unexpected type {}", c.data_type())))?;
        Ok(a.values())
    }

    /// A string column.
    pub fn strings(&self, name: &str) -> Result<&'a StringArray> {
        let c = self.column(name)?;
        c.as_any()
            .downcast_ref::<StringArray>()
            .ok_or_else(|| self.err(0, name, format!("unexpected type {}", c.data_type())))
    }
}

fn deq_slice(v: &[i16], scales: &[f64]) -> Vec<f32> {
    v.iter()
        .enumerate()
        .map(|(i, &x)| dequantize(x, scales[i % scales.len()]))
        .collect()
}

/// Decodes every row of a shard batch back into samples (delivered = quantised values).
pub fn decode_batch(batch: &RecordBatch, l: &Layout, path: &Path) -> Result<Vec<Sample>> {
    let d = &l.dims;
    let c = Columns::new(batch, path);
    let token = c.strings(col::TOKEN)?;
    let log = c.strings(col::LOG_NAME)?;
    let loc = c.strings(col::LOCATION)?;
    let st = c.strings(col::SCENARIO_TYPE)?;
    let ts = c.prim::<Int64Type>(col::TIMESTAMP_US)?;
    let (anchor, _) = c.list::<Float64Type>(col::ANCHOR, 3)?;
    let i16s = |name: &str, size: usize| c.list::<Int16Type>(name, size).map(|x| x.0);
    let ego_h = i16s(col::EGO_HISTORY, d.h1 * 5)?;
    let ego_hv = c.bools(col::EGO_HISTORY_VALID, d.h1)?;
    let ego_f = i16s(col::EGO_FUTURE, d.t * 3)?;
    let ego_fv = c.bools(col::EGO_FUTURE_VALID, d.t)?;
    let ego_e = i16s(col::EGO_FUTURE_EVAL, d.t10 * 3)?;
    let ego_ev = c.bools(col::EGO_FUTURE_EVAL_VALID, d.t10)?;
    let ag_h = i16s(col::AGENTS_HISTORY, d.n * d.h1 * 5)?;
    let ag_hv = c.bools(col::AGENTS_HISTORY_VALID, d.n * d.h1)?;
    let ag_sz = i16s(col::AGENTS_SIZE, d.n * 2)?;
    let (ag_cat, _) = c.list::<UInt8Type>(col::AGENTS_CATEGORY, d.n)?;
    let ag_f = i16s(col::AGENTS_FUTURE, d.n * d.t * 3)?;
    let ag_fv = c.bools(col::AGENTS_FUTURE_VALID, d.n * d.t)?;
    let st_o = i16s(col::STATIC_OBJECTS, d.s * 5)?;
    let (st_c, _) = c.list::<UInt8Type>(col::STATIC_CATEGORY, d.s)?;
    let st_v = c.bools(col::STATIC_VALID, d.s)?;
    let (lane_ids, _) = c.list::<UInt32Type>(col::MAP_LANE_IDS, d.m)?;
    let (lane_tl, _) = c.list::<UInt8Type>(col::MAP_LANE_TRAFFIC_LIGHT, d.m)?;
    let lane_or = c.bools(col::MAP_LANE_ON_ROUTE, d.m)?;
    let (poly_ids, _) = c.list::<UInt32Type>(col::MAP_POLYGON_IDS, d.p)?;
    let routes = i16s(col::ROUTES, d.l * d.r * 3)?;
    let routes_pv = c.bools(col::ROUTES_POINT_VALID, d.l * d.r)?;
    let routes_v = c.bools(col::ROUTES_VALID, d.l)?;
    let e = l.route_elements;
    let (route_ids, _) = c.list::<UInt32Type>(col::ROUTE_ELEMENT_IDS, d.l * e)?;
    let mlat = c.prim::<Int16Type>(col::MODE_LAT)?;
    let mlon = c.prim::<Int16Type>(col::MODE_LON)?;
    let mode = c.prim::<Int16Type>(col::MODE)?;
    let (knn_a, _) = c.list::<UInt16Type>(col::KNN_AGENTS, d.t * d.ka)?;
    let (knn_m, _) = c.list::<UInt16Type>(col::KNN_MAP, d.t * d.km)?;

    fn rows<T: Copy>(v: &[T], size: usize, r: usize) -> &[T] {
        &v[r * size..(r + 1) * size]
    }
    let mut out = Vec::with_capacity(batch.num_rows());
    for r in 0..batch.num_rows() {
        let a = rows(anchor, 3, r);
        out.push(Sample {
            id: SampleId {
                token: token.value(r).to_string(),
                log_name: log.value(r).to_string(),
                location: loc.value(r).to_string(),
                scenario_type: st.value(r).to_string(),
                timestamp_us: ts[r],
                anchor: [a[0], a[1], a[2]],
            },
            ego_history: deq_slice(rows(ego_h, d.h1 * 5, r), &POSE_SCALES),
            ego_history_valid: rows(&ego_hv, d.h1, r).to_vec(),
            ego_future: deq_slice(rows(ego_f, d.t * 3, r), &FUT_SCALES),
            ego_future_valid: rows(&ego_fv, d.t, r).to_vec(),
            ego_future_eval: deq_slice(rows(ego_e, d.t10 * 3, r), &FUT_SCALES),
            ego_future_eval_valid: rows(&ego_ev, d.t10, r).to_vec(),
            agents_history: deq_slice(rows(ag_h, d.n * d.h1 * 5, r), &POSE_SCALES),
            agents_history_valid: rows(&ag_hv, d.n * d.h1, r).to_vec(),
            agents_size: deq_slice(rows(ag_sz, d.n * 2, r), &SIZE_SCALES),
            agents_category: rows(ag_cat, d.n, r).to_vec(),
            agents_future: deq_slice(rows(ag_f, d.n * d.t * 3, r), &FUT_SCALES),
            agents_future_valid: rows(&ag_fv, d.n * d.t, r).to_vec(),
            static_objects: deq_slice(rows(st_o, d.s * 5, r), &STATIC_SCALES),
            static_category: rows(st_c, d.s, r).to_vec(),
            static_valid: rows(&st_v, d.s, r).to_vec(),
            map_lane_ids: rows(lane_ids, d.m, r).to_vec(),
            map_lane_traffic_light: rows(lane_tl, d.m, r).to_vec(),
            map_lane_on_route: rows(&lane_or, d.m, r).to_vec(),
            map_polygon_ids: rows(poly_ids, d.p, r).to_vec(),
            routes: deq_slice(rows(routes, d.l * d.r * 3, r), &FUT_SCALES),
            routes_point_valid: rows(&routes_pv, d.l * d.r, r).to_vec(),
            routes_valid: rows(&routes_v, d.l, r).to_vec(),
            route_element_ids: rows(route_ids, d.l * e, r).to_vec(),
            mode_lat: mlat[r] as i32,
            mode_lon: mlon[r] as i32,
            mode: mode[r] as i32,
            knn_agents: rows(knn_a, d.t * d.ka, r).to_vec(),
            knn_map: rows(knn_m, d.t * d.km, r).to_vec(),
        });
    }
    Ok(out)
}
