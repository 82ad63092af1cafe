//! Plain map-pack types: elements, kinds, raster, pack.

/// Kind of a map-pack element; also the `category` channel of map points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum ElementKind {
    /// A lane.
    Lane = 0,
    /// A lane connector.
    LaneConnector = 1,
    /// A crosswalk polygon.
    Crosswalk = 2,
    /// A stop line polygon.
    StopLine = 3,
    /// An intersection polygon.
    Intersection = 4,
    /// A car park polygon.
    CarPark = 5,
    /// A walkway polygon.
    Walkway = 6,
}

impl ElementKind {
    /// True for lanes and lane connectors (polyline elements with left/right boundaries).
    pub fn is_lane_like(&self) -> bool {
        matches!(self, ElementKind::Lane | ElementKind::LaneConnector)
    }

    /// From the stored u8.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Lane,
            1 => Self::LaneConnector,
            2 => Self::Crosswalk,
            3 => Self::StopLine,
            4 => Self::Intersection,
            5 => Self::CarPark,
            6 => Self::Walkway,
            _ => return None,
        })
    }
}

/// One element of the pack. Ids are dense: lanes (by fid), then connectors (by fid), then
/// polygons (by kind, fid).
#[derive(Debug, Clone, PartialEq)]
pub struct MapElement {
    /// Dense id = index in `MapPack::elements`.
    pub id: u32,
    /// nuPlan fid in its layer.
    pub fid: i64,
    /// Kind.
    pub kind: ElementKind,
    /// Parent roadblock (lane) or roadblock connector (connector) fid; -1 for polygons.
    pub roadblock_fid: i64,
    /// Centreline (lanes/connectors) or outer ring (polygons), N_p points, location frame.
    pub center: Vec<[f32; 2]>,
    /// Left boundary, N_p points (empty for polygons).
    pub left: Vec<[f32; 2]>,
    /// Right boundary, N_p points (empty for polygons).
    pub right: Vec<[f32; 2]>,
    /// Speed limit in m/s, `None` when the map has none.
    pub speed_limit_mps: Option<f32>,
    /// Connector with a traffic light.
    pub has_traffic_light: bool,
    /// Successor element ids in travel direction.
    pub successors: Vec<u32>,
    /// Predecessor element ids.
    pub predecessors: Vec<u32>,
    /// Left neighbour lane id.
    pub left_neighbor: Option<u32>,
    /// Right neighbour lane id.
    pub right_neighbor: Option<u32>,
}

/// Bit-per-cell drivable-area raster in the location frame. Cell (col, row) covers
/// `[origin.x + col*cell, +cell) x [origin.y + row*cell, +cell)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DrivableRaster {
    /// Location-frame coordinates of the lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    /// Cell size in metres.
    pub cell_m: f64,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major bits, LSB first within each byte; 1 = drivable.
    pub bits: Vec<u8>,
}

impl DrivableRaster {
    /// True if the location-frame point lies in a drivable cell (false outside the raster).
    pub fn is_drivable(&self, x: f64, y: f64) -> bool {
        let c = ((x - self.origin[0]) / self.cell_m).floor();
        let r = ((y - self.origin[1]) / self.cell_m).floor();
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return false;
        }
        let i = r as usize * self.width as usize + c as usize;
        self.bits[i / 8] >> (i % 8) & 1 == 1
    }
}

/// The compiled map of one location.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapPack {
    /// Location name.
    pub location: String,
    /// Map version.
    pub version: String,
    /// EPSG code of the UTM zone.
    pub epsg: u32,
    /// UTM coordinates of the location frame's origin.
    pub origin: [f64; 2],
    /// Points per element (N_p).
    pub points_per_element: usize,
    /// Elements, id = index.
    pub elements: Vec<MapElement>,
    /// Drivable raster.
    pub raster: DrivableRaster,
    /// blake3 of the source GeoPackage, for staleness checks.
    pub source_blake3: String,
}
