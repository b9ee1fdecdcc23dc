//! Geodesy on a reference ellipsoid: radii of curvature, the paper's
//! curvatures ρ1/ρ2, north/east ↔ latitude/longitude increments, and an
//! accurate geodesic distance for scoring.
//!
//! Angles are radians inside; constructors and getters with `_deg` exist for
//! the edges. Longitudes are kept in (−π, π] so the antimeridian is crossed
//! cleanly.

use geographiclib_rs::{DirectGeodesic, Geodesic, InverseGeodesic};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Latitudes closer to a pole than this (rad) are refused for dead reckoning:
/// the parallel curvature ρ2 = 1/(N cos φ) diverges there.
pub const MAX_ABS_LAT_RAD: f64 = 89.99 * PI / 180.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeoError {
    #[error("latitude {lat_deg:.5}° is too close to a pole for north/east dead reckoning (limit ±89.99°)")]
    NearPole { lat_deg: f64 },
    #[error("non-finite value in geodetic computation ({what})")]
    NonFinite { what: &'static str },
    #[error("invalid ellipsoid: a = {a_m} m, b = {b_m} m (need 0 < b ≤ a)")]
    BadEllipsoid { a_m: f64, b_m: f64 },
}

/// A reference ellipsoid given by its semi-axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ellipsoid {
    a_m: f64,
    b_m: f64,
}

/// Named ellipsoids selectable in configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EllipsoidName {
    #[default]
    Wgs84,
    Grs80,
    /// The 2005 paper's ellipsoid: a = 6378137 m, b = 6356755 m.
    Paper,
}

impl EllipsoidName {
    pub fn ellipsoid(self) -> Ellipsoid {
        match self {
            EllipsoidName::Wgs84 => Ellipsoid::WGS84,
            EllipsoidName::Grs80 => Ellipsoid::GRS80,
            EllipsoidName::Paper => Ellipsoid::PAPER,
        }
    }
}

impl Default for Ellipsoid {
    fn default() -> Self {
        Ellipsoid::WGS84
    }
}

impl Ellipsoid {
    /// WGS-84: a = 6378137 m, 1/f = 298.257223563.
    pub const WGS84: Ellipsoid = Ellipsoid {
        a_m: 6_378_137.0,
        b_m: 6_378_137.0 * (1.0 - 1.0 / 298.257_223_563),
    };
    /// GRS 80: a = 6378137 m, 1/f = 298.257222101.
    pub const GRS80: Ellipsoid = Ellipsoid {
        a_m: 6_378_137.0,
        b_m: 6_378_137.0 * (1.0 - 1.0 / 298.257_222_101),
    };
    /// The paper's ellipsoid (section 2): a = 6378137 m, b = 6356755 m.
    pub const PAPER: Ellipsoid = Ellipsoid {
        a_m: 6_378_137.0,
        b_m: 6_356_755.0,
    };

    pub fn from_axes_m(a_m: f64, b_m: f64) -> Result<Self, GeoError> {
        if !(a_m.is_finite() && b_m.is_finite() && b_m > 0.0 && b_m <= a_m) {
            return Err(GeoError::BadEllipsoid { a_m, b_m });
        }
        Ok(Ellipsoid { a_m, b_m })
    }

    pub fn semi_major_m(&self) -> f64 {
        self.a_m
    }
    pub fn semi_minor_m(&self) -> f64 {
        self.b_m
    }
    pub fn flattening(&self) -> f64 {
        (self.a_m - self.b_m) / self.a_m
    }
    /// First eccentricity squared, e² = (a² − b²)/a².
    pub fn e2(&self) -> f64 {
        (self.a_m * self.a_m - self.b_m * self.b_m) / (self.a_m * self.a_m)
    }

    /// Meridian radius of curvature M(φ) (m).
    pub fn meridian_radius_m(&self, lat_rad: f64) -> f64 {
        let s = lat_rad.sin();
        let w2 = 1.0 - self.e2() * s * s;
        self.a_m * (1.0 - self.e2()) / (w2 * w2.sqrt())
    }

    /// Prime-vertical radius of curvature N(φ) (m).
    pub fn prime_vertical_radius_m(&self, lat_rad: f64) -> f64 {
        let s = lat_rad.sin();
        self.a_m / (1.0 - self.e2() * s * s).sqrt()
    }

    /// The paper's ρ1: meridian curvature 1/M (rad of latitude per metre north).
    pub fn rho1_rad_per_m(&self, lat_rad: f64) -> f64 {
        1.0 / self.meridian_radius_m(lat_rad)
    }

    /// The paper's ρ2: parallel curvature 1/(N cos φ) (rad of longitude per
    /// metre east). Refused near the poles.
    pub fn rho2_rad_per_m(&self, lat_rad: f64) -> Result<f64, GeoError> {
        check_lat(lat_rad)?;
        Ok(1.0 / (self.prime_vertical_radius_m(lat_rad) * lat_rad.cos()))
    }

    /// Latitude/longitude increments (rad) for a small north/east displacement
    /// (m) starting at `lat_rad`. Curvatures are taken at the mid-latitude of
    /// the step, which makes the step second-order accurate.
    pub fn ne_to_dlatlon(
        &self,
        lat_rad: f64,
        d_north_m: f64,
        d_east_m: f64,
    ) -> Result<(f64, f64), GeoError> {
        if !(lat_rad.is_finite() && d_north_m.is_finite() && d_east_m.is_finite()) {
            return Err(GeoError::NonFinite {
                what: "ne_to_dlatlon input",
            });
        }
        check_lat(lat_rad)?;
        let dlat0 = d_north_m * self.rho1_rad_per_m(lat_rad);
        let mid = lat_rad + 0.5 * dlat0;
        let dlat = d_north_m * self.rho1_rad_per_m(mid);
        let mid = lat_rad + 0.5 * dlat;
        let dlon = d_east_m * self.rho2_rad_per_m(mid)?;
        Ok((dlat, dlon))
    }

    /// Inverse of [`Self::ne_to_dlatlon`]: the north/east displacement (m)
    /// for latitude/longitude increments (rad) starting at `lat_rad`.
    pub fn dlatlon_to_ne(
        &self,
        lat_rad: f64,
        dlat_rad: f64,
        dlon_rad: f64,
    ) -> Result<(f64, f64), GeoError> {
        let mid = lat_rad + 0.5 * dlat_rad;
        check_lat(lat_rad)?;
        check_lat(mid)?;
        let d_north_m = dlat_rad / self.rho1_rad_per_m(mid);
        let d_east_m = wrap_pi(dlon_rad) / self.rho2_rad_per_m(mid)?;
        Ok((d_north_m, d_east_m))
    }

    /// Move `p` by a small north/east displacement (one dead-reckoning step).
    pub fn offset(&self, p: GeoPoint, d_north_m: f64, d_east_m: f64) -> Result<GeoPoint, GeoError> {
        let (dlat, dlon) = self.ne_to_dlatlon(p.lat_rad, d_north_m, d_east_m)?;
        let lat = p.lat_rad + dlat;
        check_lat(lat)?;
        Ok(GeoPoint::from_radians(lat, p.lon_rad + dlon))
    }

    /// North/east position of `p` relative to `origin` in a local tangent
    /// approximation (radii at the mid-latitude). Over 10 km its error
    /// against the geodesic is below a few centimetres (tested).
    pub fn local_ne_m(&self, origin: GeoPoint, p: GeoPoint) -> Result<(f64, f64), GeoError> {
        self.dlatlon_to_ne(
            origin.lat_rad,
            p.lat_rad - origin.lat_rad,
            p.lon_rad - origin.lon_rad,
        )
    }

    /// The geodesic behind [`Self::distance_m`] and [`Self::direct`]; build
    /// it once when computing many distances (the same results, bit for bit).
    pub fn geodesic(&self) -> Geodesic {
        Geodesic::new(self.a_m, self.flattening())
    }

    /// Geodesic distance (m) between two points (Karney's algorithm, via
    /// geographiclib-rs): the scoring distance.
    pub fn distance_m(&self, p1: GeoPoint, p2: GeoPoint) -> f64 {
        self.geodesic()
            .inverse(p1.lat_deg(), p1.lon_deg(), p2.lat_deg(), p2.lon_deg())
    }

    /// Point reached from `p` along a geodesic of initial azimuth `azimuth_deg`
    /// (clockwise from north) and length `distance_m`.
    pub fn direct(&self, p: GeoPoint, azimuth_deg: f64, distance_m: f64) -> GeoPoint {
        let (lat, lon) = self
            .geodesic()
            .direct(p.lat_deg(), p.lon_deg(), azimuth_deg, distance_m);
        GeoPoint::from_degrees(lat, lon)
    }
}

fn check_lat(lat_rad: f64) -> Result<(), GeoError> {
    if !lat_rad.is_finite() {
        return Err(GeoError::NonFinite { what: "latitude" });
    }
    if lat_rad.abs() > MAX_ABS_LAT_RAD {
        return Err(GeoError::NearPole {
            lat_deg: lat_rad.to_degrees(),
        });
    }
    Ok(())
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a_rad: f64) -> f64 {
    let mut x = (a_rad + PI).rem_euclid(2.0 * PI) - PI;
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// Wrap degrees to [0, 360).
pub fn wrap_360(a_deg: f64) -> f64 {
    let x = a_deg.rem_euclid(360.0);
    if x >= 360.0 {
        0.0
    } else {
        x
    }
}

/// Wrap degrees to (−180, 180].
pub fn wrap_180(a_deg: f64) -> f64 {
    wrap_pi(a_deg.to_radians()).to_degrees()
}

/// A geodetic position (latitude, longitude) on the ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoPoint {
    pub lat_rad: f64,
    /// Always in (−π, π].
    pub lon_rad: f64,
}

impl GeoPoint {
    pub fn from_radians(lat_rad: f64, lon_rad: f64) -> Self {
        GeoPoint {
            lat_rad,
            lon_rad: wrap_pi(lon_rad),
        }
    }
    pub fn from_degrees(lat_deg: f64, lon_deg: f64) -> Self {
        Self::from_radians(lat_deg.to_radians(), lon_deg.to_radians())
    }
    pub fn lat_deg(&self) -> f64 {
        self.lat_rad.to_degrees()
    }
    pub fn lon_deg(&self) -> f64 {
        self.lon_rad.to_degrees()
    }
    pub fn is_finite(&self) -> bool {
        self.lat_rad.is_finite() && self.lon_rad.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps() {
        assert!((wrap_360(-0.5) - 359.5).abs() < 1e-12);
        assert!((wrap_360(720.25) - 0.25).abs() < 1e-12);
        assert!((wrap_180(190.0) + 170.0).abs() < 1e-12);
        assert!((wrap_180(-180.0) - 180.0).abs() < 1e-12);
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
    }

    #[test]
    fn bad_ellipsoid_refused() {
        assert!(Ellipsoid::from_axes_m(1.0, 2.0).is_err());
        assert!(Ellipsoid::from_axes_m(f64::NAN, 2.0).is_err());
        assert!(Ellipsoid::from_axes_m(6378137.0, 6356752.0).is_ok());
    }
}
