"""Car-roof LiDAR simulation speed: the VLP-16 model driving 1 km at 20 km/h.

    python bench/bench_lidar.py --length 1000

180 s of sensor time, 1,800 revolutions of 16 x 1,800 beams (51.8 M beams; the 8 upward
beams need no casting). The road: two lanes, ruts, class B roughness, a gentle S-bend.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

from roadmetry.simulate.alignment import Alignment, arc, straight
from roadmetry.simulate.lidar import LidarModel, PoseError, drive
from roadmetry.simulate.surface import ISO8608_GD0, RoadSurface, Rut


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--length", type=float, default=1000.0)
    a = ap.parse_args(argv)
    n = a.length
    road = Alignment([straight(n * 0.3), arc(n * 0.2, 400.0), arc(n * 0.2, -400.0),
                      straight(n * 0.3 + 20.0)])
    surface = RoadSurface(ruts=(Rut(-2.625, (0, n), (5, 25)), Rut(-0.875, (0, n), (3, 12))),
                          roughness_gd0=ISO8608_GD0["B"], length_m=n + 20.0,
                          curvature=road.curvature)
    model = LidarModel()
    t0 = time.perf_counter()
    run = drive(surface, road, model, start_m=0.0, end_m=n, pose_error=PoseError(), seed=1)
    seconds = time.perf_counter() - t0
    revolutions = len(run.true_poses)
    beams = revolutions * len(model.elevations_deg) * int(round(360 / model.azimuth_step_deg))
    print(json.dumps({"length_m": n, "sensor_time_s": round(n / (model.speed_kmh / 3.6), 1),
                      "revolutions": revolutions, "beams": beams, "points": len(run.points),
                      "seconds": round(seconds, 1), "mbeams_per_s": round(beams / seconds / 1e6, 3),
                      "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                                           / 1024)}))


if __name__ == "__main__":
    main()
