//! Fixtures for the MCAP tests: a small hand-built `LogData` and a raw MCAP writer for
//! recordings that break (or merely follow) the carp convention.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

use carp_ingest::Token;
use carp_ingest::log::*;
use carp_ingest::map::TrafficLightStatus;

/// Frame i is at `T0 + 50 ms · i`.
pub const T0: i64 = 1_600_000_000_000_000;

pub fn tok(b: u8) -> Token {
    Token(vec![b; 8])
}

/// 6 frames, 2 scenes (named out of token order), 3 tracks numbered as the DB reader does (the
/// token-smallest one, 01.., appears only from frame 1, so it is track 2), 3 lights, 3 tags.
pub fn small_log() -> LogData {
    let scenes = vec![
        Scene {
            token: tok(0x20),
            name: "scene-a".into(),
            goal: Some(Pose2 {
                x: 664_800.25,
                y: 3_999_500.5,
                heading: -1.25,
            }),
            roadblock_ids: vec![10, 20, 30],
        },
        Scene {
            token: tok(0x10),
            name: "scene-b".into(),
            goal: None,
            roadblock_ids: vec![],
        },
    ];
    let frames: Vec<Frame> = (0..6)
        .map(|i| Frame {
            token: tok(0x30 + i as u8),
            timestamp_us: T0 + 50_000 * i,
            scene: if i < 3 { 0 } else { 1 },
            ego: EgoState {
                x: 664_700.0 + 0.1 * i as f64 + 1.0 / 3.0,
                y: 3_999_400.0 - 0.7 * i as f64,
                heading: 0.3 + 0.01 * i as f64,
                vx: 5.0 + 0.125 * i as f64,
                vy: -0.01,
                ax: 0.2,
                ay: -0.05 * i as f64,
                yaw_rate: 0.001 * i as f64,
            },
        })
        .collect();
    let tracks = vec![
        Track {
            token: tok(0xaa),
            category: Category::Vehicle,
            width: 2.0,
            length: 4.5,
            height: 1.6,
        },
        Track {
            token: tok(0xcc),
            category: Category::TrafficCone,
            width: 0.3,
            length: 0.3,
            height: 0.5,
        },
        Track {
            token: tok(0x01),
            category: Category::Pedestrian,
            width: 0.7,
            length: 0.7,
            height: 1.8,
        },
    ];
    let mut boxes = Vec::new();
    for f in 0..6u32 {
        let tr: &[u32] = match f {
            0 => &[0, 1],
            1 | 2 => &[0, 1, 2],
            _ => &[2],
        };
        for &t in tr {
            let tk = &tracks[t as usize];
            boxes.push(TrackedBox {
                frame: f,
                track: t,
                x: 664_710.0 + f as f64 * 0.5 + t as f64,
                y: 3_999_405.0 + t as f64 * 3.0,
                yaw: 0.1 * t as f64 - 0.2,
                vx: 1.0 + t as f64,
                vy: 0.1,
                // box 1 of track 0 differs from the track size: carried by `track_size`
                width: tk.width + if t == 0 && f == 1 { 0.1 } else { 0.0 },
                length: tk.length,
                height: tk.height,
                row: boxes.len() as u32,
            });
        }
    }
    let traffic_lights = vec![
        TrafficLight {
            frame: 0,
            connector_fid: 100,
            status: TrafficLightStatus::Red,
        },
        TrafficLight {
            frame: 0,
            connector_fid: 101,
            status: TrafficLightStatus::Green,
        },
        TrafficLight {
            frame: 4,
            connector_fid: 100,
            status: TrafficLightStatus::Unknown,
        },
    ];
    let tags = vec![
        ScenarioTag {
            frame: 1,
            kind: "changing_lane".into(),
        },
        ScenarioTag {
            frame: 1,
            kind: "stationary".into(),
        },
        ScenarioTag {
            frame: 5,
            kind: "behind_bike".into(),
        },
    ];
    let mut log = LogData {
        meta: LogMeta {
            token: tok(0x77),
            log_name: "2021.05.12.22.00.38_veh-35_01008_01518".into(),
            vehicle_name: "veh-35".into(),
            date: "2021-05-12".into(),
            timestamp_us: T0 - 5,
            logfile: "2021.05.12.22.00.38_veh-35_01008_01518".into(),
            location: "las_vegas".into(),
            map_name: "us-nv-las-vegas-strip".into(),
        },
        scenes,
        frames,
        tracks,
        boxes,
        frame_boxes: vec![],
        traffic_lights,
        frame_lights: vec![],
        tags,
    };
    log.rebuild_ranges();
    log
}

/// A channel of a raw recording: topic, schema name (`""` = no schema), message encoding.
pub struct Chan<'a> {
    pub topic: &'a str,
    pub schema: &'a str,
    pub encoding: &'a str,
}

/// Writes a raw MCAP: schema texts from carp's schema registry (`{}` for unknown names),
/// messages as (channel index, log time ns, JSON text), optional `carp.log` metadata.
pub fn raw_mcap(
    path: &Path,
    chans: &[Chan<'_>],
    msgs: &[(usize, u64, String)],
    meta: Option<&[(&str, &str)]>,
) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(f).unwrap();
    let mut ids = Vec::new();
    for c in chans {
        let sid = if c.schema.is_empty() {
            0
        } else {
            let text = carp_ingest::mcap::schemas::schema_text(c.schema)
                .unwrap_or_else(|| "{}".to_string());
            w.add_schema(c.schema, "jsonschema", text.as_bytes())
                .unwrap()
        };
        ids.push(
            w.add_channel(sid, c.topic, c.encoding, &BTreeMap::new())
                .unwrap(),
        );
    }
    if let Some(m) = meta {
        w.write_metadata(&mcap::records::Metadata {
            name: "carp.log".into(),
            metadata: m
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        })
        .unwrap();
    }
    for (seq, (c, t, data)) in msgs.iter().enumerate() {
        let h = mcap::records::MessageHeader {
            channel_id: ids[*c],
            sequence: seq as u32,
            log_time: *t,
            publish_time: *t,
        };
        w.write_to_known_channel(&h, data.as_bytes()).unwrap();
    }
    w.finish().unwrap();
}

/// `{"sec":..,"nsec":..}` of a µs time.
pub fn stamp_json(us: i64) -> String {
    format!(
        r#"{{"sec":{},"nsec":{}}}"#,
        us / 1_000_000,
        (us % 1_000_000) * 1000
    )
}

/// A `carp.EgoState` message at `us` (no tokens).
pub fn ego_state_json(us: i64, x: f64, y: f64, heading: f64) -> String {
    format!(
        r#"{{"timestamp":{},"x":{x},"y":{y},"heading":{heading},"vx":1.5,"vy":0.0,"ax":0.25,"ay":0.0,"yaw_rate":0.0}}"#,
        stamp_json(us)
    )
}

/// Asserts two floats agree to ~1 ulp of UTM magnitudes (serde_json's default float parser is
/// not guaranteed to round-trip the last bit).
pub fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * a.abs().max(1.0),
        "{what}: {a} vs {b}"
    );
}

/// Field-by-field comparison of two logs (tokens, indices and texts exact; floats via `close`).
pub fn assert_same_log(a: &LogData, b: &LogData) {
    assert_eq!(a.meta, b.meta);
    assert_same_scenes(&a.scenes, &b.scenes);
    assert_same_frames(a, b);
    assert_same_objects(a, b);
    assert_eq!(a.traffic_lights, b.traffic_lights);
    assert_eq!(a.frame_lights, b.frame_lights);
    assert_eq!(a.tags, b.tags);
}

/// Summaries: meta, frame clock and tags exact, scenes via [`assert_same_scenes`].
pub fn assert_same_summary(a: &LogSummary, b: &LogSummary) {
    assert_eq!(a.meta, b.meta);
    assert_same_scenes(&a.scenes, &b.scenes);
    assert!(a.frames == b.frames, "frame stamps differ");
    assert!(a.tags == b.tags, "tags differ");
}

/// Scenes: tokens, names, routes exact; goals via `close`.
pub fn assert_same_scenes(a: &[Scene], b: &[Scene]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(
            (&x.token, &x.name, &x.roadblock_ids),
            (&y.token, &y.name, &y.roadblock_ids)
        );
        assert_eq!(x.goal.is_some(), y.goal.is_some());
        if let (Some(g), Some(h)) = (x.goal, y.goal) {
            close(g.x, h.x, "goal.x");
            close(g.y, h.y, "goal.y");
            close(g.heading, h.heading, "goal.heading");
        }
    }
}

fn assert_same_frames(a: &LogData, b: &LogData) {
    assert_eq!(a.frames.len(), b.frames.len());
    for (x, y) in a.frames.iter().zip(&b.frames) {
        assert_eq!(
            (&x.token, x.timestamp_us, x.scene),
            (&y.token, y.timestamp_us, y.scene)
        );
        let (e, f) = (x.ego, y.ego);
        for (p, q, n) in [
            (e.x, f.x, "x"),
            (e.y, f.y, "y"),
            (e.heading, f.heading, "heading"),
            (e.vx, f.vx, "vx"),
            (e.vy, f.vy, "vy"),
            (e.ax, f.ax, "ax"),
            (e.ay, f.ay, "ay"),
            (e.yaw_rate, f.yaw_rate, "yaw_rate"),
        ] {
            close(p, q, n);
        }
    }
}

fn assert_same_objects(a: &LogData, b: &LogData) {
    assert_eq!(a.tracks.len(), b.tracks.len());
    for (x, y) in a.tracks.iter().zip(&b.tracks) {
        assert_eq!((&x.token, x.category), (&y.token, y.category));
        close(x.width, y.width, "track.width");
        close(x.length, y.length, "track.length");
        close(x.height, y.height, "track.height");
    }
    assert_eq!(a.boxes.len(), b.boxes.len());
    for (x, y) in a.boxes.iter().zip(&b.boxes) {
        assert_eq!((x.frame, x.track), (y.frame, y.track));
        for (p, q, n) in [
            (x.x, y.x, "box.x"),
            (x.y, y.y, "box.y"),
            (x.yaw, y.yaw, "box.yaw"),
            (x.vx, y.vx, "box.vx"),
            (x.vy, y.vy, "box.vy"),
            (x.width, y.width, "box.width"),
            (x.length, y.length, "box.length"),
            (x.height, y.height, "box.height"),
        ] {
            close(p, q, n);
        }
    }
    assert_eq!(a.frame_boxes, b.frame_boxes);
}
