"""Reference values for tests/geodesy.rs, computed with GeographicLib's
Python implementation (Karney), independently of reckon's code.

Radii of curvature are derived numerically from geodesics: M from a short
meridian arc, N·cos(φ) from a short east-west geodesic across the parallel.
Run: python tests/python/geodesy_reference.py  (prints Rust array literals)."""
from geographiclib.geodesic import Geodesic
import math

g = Geodesic.WGS84
d = 1e-4  # degrees
print("// lat_deg, M_m, N_cos_lat_m")
for lat in [-75.0, -45.0, -10.0, 0.0, 10.0, 33.5, 60.0, 80.0]:
    m = g.Inverse(lat - d, 0.0, lat + d, 0.0)["s12"] / math.radians(2 * d)
    p = g.Inverse(lat, -d, lat, d)["s12"] / math.radians(2 * d)
    print(f"({lat:.1f}, {m:.6f}, {p:.6f}),")
print("// lat1, lon1, lat2, lon2, s12_m")
for (a, b, c, e) in [(40.0, -3.0, 40.05, -2.93), (-33.9, 151.2, -33.95, 151.28),
                     (0.0, 179.99, 0.01, -179.99), (-60.0, -179.95, -60.02, 179.97),
                     (71.0, 25.0, 71.07, 25.2), (10.0, 10.0, 10.0, 10.0)]:
    print(f"({a}, {b}, {c}, {e}, {g.Inverse(a, b, c, e)['s12']:.6f}),")
print("// lat, lon, azi, s12 -> lat2, lon2")
for (a, b, az, s) in [(45.0, 7.0, 0.0, 1000.0), (-45.0, 7.0, 180.0, 1000.0),
                      (20.0, 179.999, 90.0, 500.0), (-20.0, -179.999, 270.0, 500.0)]:
    r = g.Direct(a, b, az, s)
    print(f"({a}, {b}, {az}, {s}, {r['lat2']:.12f}, {r['lon2']:.12f}),")
