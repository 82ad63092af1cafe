//! WGS84 <-> UTM transverse Mercator (Krüger series to order n^6, after Karney 2011).
//!
//! nuPlan maps store geometry in WGS84 lon/lat while logs use the map's UTM zone, so the map
//! reader projects every vertex forward and the generator projects backward. At order n^6 the
//! series is accurate to a few nanometres within a UTM zone, far below the millimetre target.

/// WGS84 semi-major axis, metres.
const A_WGS84: f64 = 6_378_137.0;
/// WGS84 flattening.
const F_WGS84: f64 = 1.0 / 298.257_223_563;
/// UTM central scale factor.
const K0: f64 = 0.9996;
/// UTM false easting, metres.
const FALSE_EASTING: f64 = 500_000.0;
/// UTM false northing on the southern hemisphere, metres.
const FALSE_NORTHING_SOUTH: f64 = 10_000_000.0;

/// A UTM zone: number 1..=60 and hemisphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtmZone {
    /// Zone number, 1..=60.
    pub zone: u8,
    /// True for the northern hemisphere (EPSG 326xx), false for the southern (EPSG 327xx).
    pub north: bool,
}

impl UtmZone {
    /// The zone of an EPSG code 32601..=32660 or 32701..=32760, `None` for anything else.
    pub fn from_epsg(epsg: u32) -> Option<Self> {
        match epsg {
            32601..=32660 => Some(Self {
                zone: (epsg - 32600) as u8,
                north: true,
            }),
            32701..=32760 => Some(Self {
                zone: (epsg - 32700) as u8,
                north: false,
            }),
            _ => None,
        }
    }

    /// The EPSG code of this zone.
    pub fn epsg(&self) -> u32 {
        if self.north {
            32600 + self.zone as u32
        } else {
            32700 + self.zone as u32
        }
    }

    /// Central meridian in degrees.
    pub fn central_meridian_deg(&self) -> f64 {
        self.zone as f64 * 6.0 - 183.0
    }

    fn false_northing(&self) -> f64 {
        if self.north {
            0.0
        } else {
            FALSE_NORTHING_SOUTH
        }
    }
}

/// Precomputed series coefficients for one ellipsoid.
struct Series {
    a_rect: f64,
    e: f64,
    alpha: [f64; 6],
    beta: [f64; 6],
}

fn series() -> &'static Series {
    static S: std::sync::OnceLock<Series> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let f = F_WGS84;
        let n = f / (2.0 - f);
        let n2 = n * n;
        let n3 = n2 * n;
        let n4 = n3 * n;
        let n5 = n4 * n;
        let n6 = n5 * n;
        let a_rect = A_WGS84 / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
        let alpha = [
            n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0 - 127.0 * n5 / 288.0
                + 7891.0 * n6 / 37800.0,
            13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0 + 281.0 * n5 / 630.0
                - 1983433.0 * n6 / 1935360.0,
            61.0 * n3 / 240.0 - 103.0 * n4 / 140.0
                + 15061.0 * n5 / 26880.0
                + 167603.0 * n6 / 181440.0,
            49561.0 * n4 / 161280.0 - 179.0 * n5 / 168.0 + 6601661.0 * n6 / 7257600.0,
            34729.0 * n5 / 80640.0 - 3418889.0 * n6 / 1995840.0,
            212378941.0 * n6 / 319334400.0,
        ];
        let beta = [
            n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0 - n4 / 360.0 - 81.0 * n5 / 512.0
                + 96199.0 * n6 / 604800.0,
            n2 / 48.0 + n3 / 15.0 - 437.0 * n4 / 1440.0 + 46.0 * n5 / 105.0
                - 1118711.0 * n6 / 3870720.0,
            17.0 * n3 / 480.0 - 37.0 * n4 / 840.0 - 209.0 * n5 / 4480.0 + 5569.0 * n6 / 90720.0,
            4397.0 * n4 / 161280.0 - 11.0 * n5 / 504.0 - 830251.0 * n6 / 7257600.0,
            4583.0 * n5 / 161280.0 - 108847.0 * n6 / 3991680.0,
            20648693.0 * n6 / 638668800.0,
        ];
        Series {
            a_rect,
            e: (f * (2.0 - f)).sqrt(),
            alpha,
            beta,
        }
    })
}

/// Projects WGS84 (lon, lat) in degrees to UTM (easting, northing) in metres.
pub fn wgs84_to_utm(lon_deg: f64, lat_deg: f64, zone: UtmZone) -> (f64, f64) {
    let s = series();
    let phi = lat_deg.to_radians();
    let lam = (lon_deg - zone.central_meridian_deg()).to_radians();
    let sin_phi = phi.sin();
    // tan of the conformal latitude
    let t = (sin_phi.atanh() - s.e * (s.e * sin_phi).atanh()).sinh();
    let xi_p = t.atan2(lam.cos());
    let eta_p = (lam.sin() / (1.0 + t * t).sqrt()).atanh();
    let mut xi = xi_p;
    let mut eta = eta_p;
    for (j, a) in s.alpha.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xi += a * (k * xi_p).sin() * (k * eta_p).cosh();
        eta += a * (k * xi_p).cos() * (k * eta_p).sinh();
    }
    (
        FALSE_EASTING + K0 * s.a_rect * eta,
        zone.false_northing() + K0 * s.a_rect * xi,
    )
}

/// Inverse projection: UTM (easting, northing) in metres to WGS84 (lon, lat) in degrees.
pub fn utm_to_wgs84(easting: f64, northing: f64, zone: UtmZone) -> (f64, f64) {
    let s = series();
    let xi = (northing - zone.false_northing()) / (K0 * s.a_rect);
    let eta = (easting - FALSE_EASTING) / (K0 * s.a_rect);
    let mut xi_p = xi;
    let mut eta_p = eta;
    for (j, b) in s.beta.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xi_p -= b * (k * xi).sin() * (k * eta).cosh();
        eta_p -= b * (k * xi).cos() * (k * eta).sinh();
    }
    let tau_p = xi_p.sin() / (eta_p.sinh().powi(2) + xi_p.cos().powi(2)).sqrt();
    let lam = eta_p.sinh().atan2(xi_p.cos());
    // Newton iteration for tau = tan(phi) from the conformal tau' (Karney 2011, eq. 19-21).
    let e2 = s.e * s.e;
    let mut tau = tau_p;
    for _ in 0..8 {
        let sigma = (s.e * (s.e * tau / (1.0 + tau * tau).sqrt()).atanh()).sinh();
        let tau_i = tau * (1.0 + sigma * sigma).sqrt() - sigma * (1.0 + tau * tau).sqrt();
        let d = (tau_p - tau_i) / (1.0 + tau_i * tau_i).sqrt() * (1.0 + (1.0 - e2) * tau * tau)
            / ((1.0 - e2) * (1.0 + tau * tau).sqrt());
        tau += d;
        if d.abs() < 1e-14 {
            break;
        }
    }
    (
        zone.central_meridian_deg() + lam.to_degrees(),
        tau.atan().to_degrees(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference points computed independently with pyproj 3.7 (PROJ 9.5):
    /// `Transformer.from_crs(4326, EPSG, always_xy=True).transform(lon, lat)`.
    /// Each row: EPSG, lon, lat, easting, northing.
    const PYPROJ_REFERENCE: &[(u32, f64, f64, f64, f64)] = include!("proj_reference.in");

    #[test]
    fn forward_matches_pyproj_to_the_millimetre() {
        for &(epsg, lon, lat, e_ref, n_ref) in PYPROJ_REFERENCE {
            let zone = UtmZone::from_epsg(epsg).unwrap();
            let (e, n) = wgs84_to_utm(lon, lat, zone);
            assert!(
                (e - e_ref).abs() < 1e-3 && (n - n_ref).abs() < 1e-3,
                "EPSG:{epsg} ({lon}, {lat}): got ({e:.4}, {n:.4}), pyproj ({e_ref:.4}, {n_ref:.4})"
            );
        }
    }

    #[test]
    fn inverse_matches_pyproj() {
        for &(epsg, lon_ref, lat_ref, e, n) in PYPROJ_REFERENCE {
            let zone = UtmZone::from_epsg(epsg).unwrap();
            let (lon, lat) = utm_to_wgs84(e, n, zone);
            // 1e-8 degrees is about a millimetre.
            assert!(
                (lon - lon_ref).abs() < 1e-8 && (lat - lat_ref).abs() < 1e-8,
                "EPSG:{epsg} ({e}, {n}): got ({lon:.10}, {lat:.10}), pyproj ({lon_ref}, {lat_ref})"
            );
        }
    }

    #[test]
    fn central_meridian_on_equator_is_false_easting() {
        let z = UtmZone {
            zone: 31,
            north: true,
        };
        let (e, n) = wgs84_to_utm(3.0, 0.0, z);
        assert!((e - 500_000.0).abs() < 1e-9 && n.abs() < 1e-9);
    }

    #[test]
    fn epsg_round_trip() {
        for epsg in [32611, 32619, 32617, 32648, 32733] {
            assert_eq!(UtmZone::from_epsg(epsg).unwrap().epsg(), epsg);
        }
        assert!(UtmZone::from_epsg(4326).is_none());
    }
}
