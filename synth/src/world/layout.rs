//! The street plan, in local metres (x east, y north) around the location anchor.
//!
//! ```text
//!   A.N ──────── road 2 (curved, 3 lanes) ──────── B.N
//!    │   [car park]                                  │
//!   A ─────────── road 1 (straight, 3 lanes) ─────── B (T, signalised)
//!   │\ road 3 west/south (2)   road 4 (3)           road 5 (2)
//!   └─────────────────────── C (T, signalised) ──────┘
//! ```
//! A is a signalised 4-way intersection; B and C are signalised T-junctions. Every arm joins
//! a road, so the network is closed and vehicles circulate forever.

use crate::geom::P;

/// Arm directions: 0 east, 1 north, 2 west, 3 south.
pub type Dir = usize;

/// Unit vector of an arm direction.
pub fn dir_vec(d: Dir) -> P {
    match d % 4 {
        0 => [1.0, 0.0],
        1 => [0.0, 1.0],
        2 => [-1.0, 0.0],
        _ => [0.0, -1.0],
    }
}

/// A junction of the plan.
#[derive(Debug, Clone)]
pub struct JunctionSpec {
    /// Centre.
    pub center: P,
    /// Half size of the square.
    pub half: f64,
    /// Arms present.
    pub arms: Vec<Dir>,
    /// Signal cycle offset, seconds.
    pub offset: f64,
}

/// A road between two junction arms.
#[derive(Debug, Clone)]
pub struct RoadSpec {
    /// (junction, arm) where the forward direction starts.
    pub from: (usize, Dir),
    /// (junction, arm) where it ends.
    pub to: (usize, Dir),
    /// Interior waypoints (corners get fillets).
    pub via: Vec<P>,
    /// Lanes per direction.
    pub lanes: usize,
    /// Speed limit, m/s.
    pub speed: f64,
}

/// The plan: junctions, roads, car park rectangle and driveway rectangle.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Junctions.
    pub junctions: Vec<JunctionSpec>,
    /// Roads.
    pub roads: Vec<RoadSpec>,
    /// Car park (x0, y0, x1, y1).
    pub carpark: [f64; 4],
    /// Driveway from road 1 to the car park (x0, y0, x1, y1).
    pub driveway: [f64; 4],
}

/// 30 mph and 40 mph in m/s (devkit fixtures show 13.41 and 20.12).
const MPH30: f64 = 13.41;
const MPH40: f64 = 17.88;

/// The fixed plan (same for every location; only the anchor differs).
pub fn plan() -> Plan {
    let half = 17.0;
    Plan {
        junctions: vec![
            JunctionSpec {
                center: [0.0, 0.0],
                half,
                arms: vec![0, 1, 2, 3],
                offset: 0.0,
            },
            JunctionSpec {
                center: [320.0, 0.0],
                half,
                arms: vec![1, 2, 3],
                offset: 23.0,
            },
            JunctionSpec {
                center: [160.0, -260.0],
                half,
                arms: vec![0, 1, 2],
                offset: 41.0,
            },
        ],
        roads: vec![
            RoadSpec {
                from: (0, 0),
                to: (1, 2),
                via: vec![],
                lanes: 3,
                speed: MPH40,
            },
            RoadSpec {
                from: (0, 1),
                to: (1, 1),
                via: vec![[0.0, 200.0], [320.0, 200.0]],
                lanes: 3,
                speed: MPH30,
            },
            RoadSpec {
                from: (0, 2),
                to: (2, 2),
                via: vec![[-200.0, 0.0], [-200.0, -260.0]],
                lanes: 2,
                speed: MPH30,
            },
            RoadSpec {
                from: (0, 3),
                to: (2, 1),
                via: vec![[0.0, -120.0], [160.0, -120.0]],
                lanes: 3,
                speed: MPH30,
            },
            RoadSpec {
                from: (1, 3),
                to: (2, 0),
                via: vec![[320.0, -260.0]],
                lanes: 2,
                speed: MPH30,
            },
        ],
        carpark: [45.0, 35.0, 125.0, 95.0],
        driveway: [76.0, 10.5, 88.0, 35.0],
    }
}
