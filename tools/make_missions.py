#!/usr/bin/env python3
"""Regenerates the mission files in missions/: the QGC plans (take off at the vehicle's start,
one waypoint at its target, land there; geodetic about PX4 SITL's home, which is
`fieldpilot sim`'s default world origin) and the hand-made corridor world. The other two
worlds come from the seeded generators:

    fieldpilot world --scenario crossing --dmin 0.9 --n 9 --seed 4 --out missions/worlds/forest_crossing.toml
    fieldpilot world --scenario trap --seed 2 --out missions/worlds/trap_escape.toml
    fieldpilot world --scenario crossing --dmin 0.7 --n 15 --agents 3 --seed 1434932655048627015 \
        --out missions/worlds/dense_forest.toml
    python3 tools/make_missions.py
"""
import json
import math
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HOME = (47.397742, 8.545594, 488.0)
EARTH_RADIUS_M = 6371000.0


def geo(x_east, y_north):
    """Latitude, longitude of a point of the world's ENU plane (small-offset approximation:
    under 1 mm from the simulator's azimuthal-equidistant projection at these distances)."""
    lat = HOME[0] + math.degrees(y_north / EARTH_RADIUS_M)
    lon = HOME[1] + math.degrees(x_east / (EARTH_RADIUS_M * math.cos(math.radians(HOME[0]))))
    return lat, lon


def plan(name, start_xy, target_xy, alt=2.5):
    items = [{"type": "SimpleItem", "doJumpId": 1, "command": 22, "frame": 3, "autoContinue": True,
              "params": [0, 0, 0, None, *geo(*start_xy), alt]},
             {"type": "SimpleItem", "doJumpId": 2, "command": 16, "frame": 3, "autoContinue": True,
              "params": [0, 0.3, 0, None, *geo(*target_xy), alt]},
             {"type": "SimpleItem", "doJumpId": 3, "command": 21, "frame": 3, "autoContinue": True,
              "params": [0, 0, 0, None, *geo(*target_xy), 0]}]
    p = {"fileType": "Plan", "version": 1, "groundStation": "fieldpilot",
         "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
         "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 1, "hoverSpeed": 1,
                     "globalPlanAltitudeMode": 1, "plannedHomePosition": list(HOME), "items": items}}
    with open(os.path.join(ROOT, "missions", f"{name}.plan"), "w") as f:
        json.dump(p, f, indent=1)
        f.write("\n")


def corridor_world():
    lines = ['# fieldpilot world (schema: missions/README.md)', 'format = "fieldpilot-world"', 'version = 1',
             'name = "corridor"', '',
             '# A 3.2 m wide corridor of r = 0.5 m pillars (x = +-2.1 m, every 1.5 m from y = -4.5 to 4.5)',
             '# with two pillars inside it to weave round. Made by tools/make_missions.py.', '',
             '[room]', 'floor_m = 0.0', 'ceiling_m = 5.0', '',
             '[[vehicles]]', 'name = "uav0"', 'start_m = [0.0, 6.0, 2.5]', 'start_yaw_rad = -1.5707963267948966',
             'target_m = [0.0, -6.0, 2.5]', 'target_yaw_rad = -1.5707963267948966', '']
    cyl = [(x, -4.5 + 1.5 * k, 0.5) for k in range(7) for x in (-2.1, 2.1)] + [(0.5, 1.5, 0.45), (-0.6, -1.5, 0.45)]
    for x, y, r in cyl:
        lines += ['[[cylinders]]', f'x_m = {x}', f'y_m = {y}', f'radius_m = {r}', 'height_m = 5.0', '']
    with open(os.path.join(ROOT, "missions", "worlds", "corridor.toml"), "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    corridor_world()
    plan("forest_crossing", (0.0, 8.0), (0.0, -8.0))   # uav0 of the generated crossing world
    plan("corridor", (0.0, 6.0), (0.0, -6.0))
    plan("trap_escape", (0.0, 0.6), (0.0, -8.0))        # uav0 of the generated trap world
    # uav0 of a (0.7, 15) forest, the paper's densest, where its controller 1 stalls (issue #15)
    plan("dense_forest", (0.0, 8.0), (0.0, -8.0))
