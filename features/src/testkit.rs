//! Builders of tiny map packs and logs for tests (this crate's and others'): polylines given in
//! the location frame, logs in UTM = location + [`ORIGIN`].

use carp_ingest::Token;
use carp_ingest::log::{
    Category, EgoState, Frame, LogData, LogMeta, Scene, Track, TrackedBox, TrafficLight,
};
use carp_ingest::map::TrafficLightStatus;
use carp_ingest::mappack::{ElementKind, MapElement, MapPack};

use crate::geom::{Pt, dist};

/// UTM coordinates of the location-frame origin used by the kit.
pub const ORIGIN: [f64; 2] = [664_000.0, 3_997_000.0];
/// Points per element of kit packs (the default N_p).
pub const KIT_POINTS: usize = 20;
/// Half lane width used for the boundaries.
pub const HALF_WIDTH: f64 = 1.75;

/// Resamples a polyline to `n >= 2` points equally spaced in arc length, endpoints kept.
pub fn resample(pts: &[Pt], n: usize) -> Vec<Pt> {
    let total: f64 = pts.windows(2).map(|w| dist(w[0], w[1])).sum();
    let mut out = Vec::with_capacity(n);
    let mut seg = 0usize;
    let mut start = 0.0;
    for i in 0..n {
        let s = total * i as f64 / (n - 1) as f64;
        while seg + 2 < pts.len() && s > start + dist(pts[seg], pts[seg + 1]) {
            start += dist(pts[seg], pts[seg + 1]);
            seg += 1;
        }
        let l = dist(pts[seg], pts[seg + 1]);
        let t = if l > 0.0 {
            ((s - start) / l).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (pts[seg], pts[seg + 1]);
        out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    out
}

/// Points of a circular arc around `c` with radius `r` from angle `a0` to `a1` (radians).
pub fn arc(c: Pt, r: f64, a0: f64, a1: f64, n: usize) -> Vec<Pt> {
    (0..n)
        .map(|i| {
            let a = a0 + (a1 - a0) * i as f64 / (n - 1) as f64;
            [c[0] + r * a.cos(), c[1] + r * a.sin()]
        })
        .collect()
}

fn to_f32(pts: &[Pt]) -> Vec<[f32; 2]> {
    pts.iter().map(|p| [p[0] as f32, p[1] as f32]).collect()
}

fn offset(pts: &[Pt], d: f64) -> Vec<Pt> {
    (0..pts.len())
        .map(|i| {
            let (a, b) = if i + 1 < pts.len() {
                (pts[i], pts[i + 1])
            } else {
                (pts[i - 1], pts[i])
            };
            let l = dist(a, b).max(1e-12);
            let n = [-(b[1] - a[1]) / l, (b[0] - a[0]) / l];
            [pts[i][0] + d * n[0], pts[i][1] + d * n[1]]
        })
        .collect()
}

/// Builds a [`MapPack`] element by element; ids are insertion order.
#[derive(Debug, Clone)]
pub struct PackBuilder {
    /// The pack being built.
    pub pack: MapPack,
}

impl PackBuilder {
    /// An empty pack at [`ORIGIN`] with [`KIT_POINTS`] points per element.
    pub fn new(location: &str) -> Self {
        Self {
            pack: MapPack {
                location: location.to_string(),
                version: "kit".into(),
                epsg: 32611,
                origin: ORIGIN,
                points_per_element: KIT_POINTS,
                ..MapPack::default()
            },
        }
    }

    fn push(
        &mut self,
        fid: i64,
        kind: ElementKind,
        roadblock_fid: i64,
        pts: &[Pt],
        light: bool,
    ) -> u32 {
        let id = self.pack.elements.len() as u32;
        let lane_like = kind.is_lane_like();
        let center = if lane_like {
            resample(pts, KIT_POINTS)
        } else {
            pts.to_vec()
        };
        self.pack.elements.push(MapElement {
            id,
            fid,
            kind,
            roadblock_fid,
            left: if lane_like {
                to_f32(&offset(&center, HALF_WIDTH))
            } else {
                Vec::new()
            },
            right: if lane_like {
                to_f32(&offset(&center, -HALF_WIDTH))
            } else {
                Vec::new()
            },
            center: to_f32(&center),
            speed_limit_mps: lane_like.then_some(15.0),
            has_traffic_light: light,
            successors: Vec::new(),
            predecessors: Vec::new(),
            left_neighbor: None,
            right_neighbor: None,
        });
        id
    }

    /// Adds a lane along `pts` (resampled to [`KIT_POINTS`]).
    pub fn lane(&mut self, fid: i64, roadblock_fid: i64, pts: &[Pt]) -> u32 {
        self.push(fid, ElementKind::Lane, roadblock_fid, pts, false)
    }

    /// Adds a lane connector along `pts` (resampled to [`KIT_POINTS`]).
    pub fn connector(&mut self, fid: i64, roadblock_fid: i64, pts: &[Pt], has_light: bool) -> u32 {
        self.push(
            fid,
            ElementKind::LaneConnector,
            roadblock_fid,
            pts,
            has_light,
        )
    }

    /// Adds a polygon with ring `ring` (kept as given).
    pub fn polygon(&mut self, kind: ElementKind, fid: i64, ring: &[Pt]) -> u32 {
        self.push(fid, kind, -1, ring, false)
    }

    /// Traffic flows from `from` into `to`.
    pub fn link(&mut self, from: u32, to: u32) {
        self.pack.elements[from as usize].successors.push(to);
        self.pack.elements[to as usize].predecessors.push(from);
    }

    /// `left` is the left neighbour of `right` (and `right` the right neighbour of `left`).
    pub fn neighbors(&mut self, left: u32, right: u32) {
        self.pack.elements[left as usize].right_neighbor = Some(right);
        self.pack.elements[right as usize].left_neighbor = Some(left);
    }

    /// The finished pack.
    pub fn build(self) -> MapPack {
        self.pack
    }
}

/// Token of kit frame `i` (8 bytes, big-endian index).
pub fn frame_token(i: usize) -> Token {
    Token((i as u64).to_be_bytes().to_vec())
}

/// Builds a [`LogData`] with one scene; positions given in the location frame.
#[derive(Debug, Clone)]
pub struct LogBuilder {
    log: LogData,
}

impl LogBuilder {
    /// `n` frames at 20 Hz, ego state of frame i = `ego(i)` (location-frame x, y).
    pub fn new(name: &str, n: usize, ego: impl Fn(usize) -> EgoState) -> Self {
        let frames = (0..n)
            .map(|i| {
                let mut e = ego(i);
                e.x += ORIGIN[0];
                e.y += ORIGIN[1];
                Frame {
                    token: frame_token(i),
                    timestamp_us: 1_600_000_000_000_000 + i as i64 * 50_000,
                    scene: 0,
                    ego: e,
                }
            })
            .collect();
        Self {
            log: LogData {
                meta: LogMeta {
                    log_name: name.to_string(),
                    map_name: "kit-town".into(),
                    ..LogMeta::default()
                },
                scenes: vec![Scene {
                    token: Token(vec![0xaa; 8]),
                    name: "scene-0000".into(),
                    goal: None,
                    roadblock_ids: Vec::new(),
                }],
                frames,
                ..LogData::default()
            },
        }
    }

    /// Sets the scene's roadblock route.
    pub fn route(mut self, roadblocks: &[i64]) -> Self {
        self.log.scenes[0].roadblock_ids = roadblocks.to_vec();
        self
    }

    /// Adds a track; `pose(i)` gives its box `(x, y, yaw, vx, vy)` (location frame) at frame i.
    pub fn track(
        &mut self,
        category: Category,
        length: f64,
        width: f64,
        pose: impl Fn(usize) -> Option<[f64; 5]>,
    ) -> u32 {
        let track = self.log.tracks.len() as u32;
        self.log.tracks.push(Track {
            token: Token(vec![0x10, track as u8]),
            category,
            width,
            length,
            height: 1.5,
        });
        for f in 0..self.log.frames.len() {
            if let Some([x, y, yaw, vx, vy]) = pose(f) {
                self.log.boxes.push(TrackedBox {
                    frame: f as u32,
                    track,
                    x: x + ORIGIN[0],
                    y: y + ORIGIN[1],
                    yaw,
                    vx,
                    vy,
                    width,
                    length,
                    height: 1.5,
                    row: self.log.boxes.len() as u32,
                });
            }
        }
        track
    }

    /// Adds a traffic-light row.
    pub fn light(&mut self, frame: usize, connector_fid: i64, status: TrafficLightStatus) {
        self.log.traffic_lights.push(TrafficLight {
            frame: frame as u32,
            connector_fid,
            status,
        });
    }

    /// Sorts boxes and lights and builds the per-frame ranges.
    pub fn build(mut self) -> LogData {
        self.log.boxes.sort_by_key(|b| (b.frame, b.track));
        self.log
            .traffic_lights
            .sort_by_key(|l| (l.frame, l.connector_fid));
        self.log.rebuild_ranges();
        self.log
    }
}

/// Ego moving in a straight line: position `start + v t (cos h, sin h)` at `t = i * 0.05 s`,
/// body velocity `(v, 0)`.
pub fn straight_ego(start: Pt, heading: f64, speed: f64) -> impl Fn(usize) -> EgoState {
    move |i| {
        let t = i as f64 * 0.05;
        EgoState {
            x: start[0] + speed * t * heading.cos(),
            y: start[1] + speed * t * heading.sin(),
            heading,
            vx: speed,
            ..EgoState::default()
        }
    }
}
