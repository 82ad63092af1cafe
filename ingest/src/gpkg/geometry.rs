//! The 2-D geometry model decoded from WKB (Z/M dropped).

/// A 2-D coordinate `[x, y]` as stored (lon/lat for EPSG:4326 layers).
pub type XY = [f64; 2];

/// A linear ring as stored in WKB (closing vertex included when the writer included it).
pub type Ring = Vec<XY>;

/// A simple-features geometry in 2-D. Empty geometries are empty vectors; an empty WKB point
/// (NaN ordinates) is `Point(None)`.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// WKB type 1.
    Point(Option<XY>),
    /// WKB type 2.
    LineString(Vec<XY>),
    /// WKB type 3: exterior ring first, then holes.
    Polygon(Vec<Ring>),
    /// WKB type 4; empty member points are dropped.
    MultiPoint(Vec<XY>),
    /// WKB type 5.
    MultiLineString(Vec<Vec<XY>>),
    /// WKB type 6.
    MultiPolygon(Vec<Vec<Ring>>),
    /// WKB type 7.
    GeometryCollection(Vec<Geometry>),
}

impl Geometry {
    /// The OGC type name, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Geometry::Point(_) => "Point",
            Geometry::LineString(_) => "LineString",
            Geometry::Polygon(_) => "Polygon",
            Geometry::MultiPoint(_) => "MultiPoint",
            Geometry::MultiLineString(_) => "MultiLineString",
            Geometry::MultiPolygon(_) => "MultiPolygon",
            Geometry::GeometryCollection(_) => "GeometryCollection",
        }
    }

    /// True if the geometry has no coordinates at all.
    pub fn is_empty(&self) -> bool {
        match self {
            Geometry::Point(p) => p.is_none(),
            Geometry::LineString(v) | Geometry::MultiPoint(v) => v.is_empty(),
            Geometry::Polygon(r) => r.iter().all(|r| r.is_empty()),
            Geometry::MultiLineString(v) => v.iter().all(|l| l.is_empty()),
            Geometry::MultiPolygon(v) => v.iter().flatten().all(|r| r.is_empty()),
            Geometry::GeometryCollection(v) => v.iter().all(Geometry::is_empty),
        }
    }
}
