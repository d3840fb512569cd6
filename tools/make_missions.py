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


def plan(name, start_xy, target_xy, alt=2.5, via=()):
    """Take off at start_xy, fly to each point of `via` and then to target_xy (0.3 m
    acceptance radius), land there."""
    items = [{"type": "SimpleItem", "doJumpId": 1, "command": 22, "frame": 3, "autoContinue": True,
              "params": [0, 0, 0, None, *geo(*start_xy), alt]}]
    for xy in list(via) + [target_xy]:
        items.append({"type": "SimpleItem", "doJumpId": len(items) + 1, "command": 16, "frame": 3,
                      "autoContinue": True, "params": [0, 0.3, 0, None, *geo(*xy), alt]})
    items.append({"type": "SimpleItem", "doJumpId": len(items) + 1, "command": 21, "frame": 3, "autoContinue": True,
                  "params": [0, 0, 0, None, *geo(*target_xy), 0]})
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


def box(c, size, yaw_deg=0.0):
    return ['[[boxes]]', f'centre_m = [{c[0]}, {c[1]}, {c[2]}]', f'size_m = [{size[0]}, {size[1]}, {size[2]}]',
            f'yaw_deg = {yaw_deg}', '']


def warehouse_world():
    """An indoor warehouse (issue #28): a 19 x 14 m hall, 6 m high, split by a partition wall with
    one 1.4 m doorway; beyond it three 7.5 m shelf rows, 4 m tall, with 2.7 m aisles; in the first
    room a 3 m crate stack, a low pallet and a steel column. The vehicle starts at the origin."""
    lines = ['# fieldpilot world (schema: missions/README.md)', 'format = "fieldpilot-world"', 'version = 1',
             'name = "warehouse"', '',
             '# A 19 x 14 m warehouse, 6 m high: a partition wall at x = 4 m with a 1.4 m doorway',
             '# (y 1.2 to 2.6 m), three shelf rows beyond it (x 6.5 to 14 m at y = -3.5, 0, 3.5 m, 0.8 m',
             '# deep, 4 m tall), a 3 m crate stack, a 0.4 m pallet and a column in the first room.',
             '# Made by tools/make_missions.py; missions/warehouse.plan flies it.', '',
             '[room]', 'floor_m = 0.0', 'ceiling_m = 6.0', '',
             '[[vehicles]]', 'name = "uav0"', 'start_m = [0.0, 0.0, 2.5]', 'start_yaw_rad = 0.0',
             'target_m = [8.0, -1.75, 2.5]', 'target_yaw_rad = 0.0', '',
             '[[cylinders]]', 'x_m = 2.0', 'y_m = 4.5', 'radius_m = 0.3', 'height_m = 6.0', '']
    t, h = 0.2, 6.0
    # Outer walls: x from -3 to 16, y from -7 to 7.
    lines += box((6.5, -7.0, h / 2), (19.0 + t, t, h)) + box((6.5, 7.0, h / 2), (19.0 + t, t, h))
    lines += box((-3.0, 0.0, h / 2), (t, 14.0, h)) + box((16.0, 0.0, h / 2), (t, 14.0, h))
    # The partition at x = 4 with its doorway from y = 1.2 to 2.6.
    lines += box((4.0, (-7.0 + 1.2) / 2, h / 2), (t, 1.2 + 7.0, h)) + box((4.0, (2.6 + 7.0) / 2, h / 2), (t, 7.0 - 2.6, h))
    for y in (-3.5, 0.0, 3.5):
        lines += box((10.25, y, 2.0), (7.5, 0.8, 4.0))
    lines += box((1.5, -1.5, 1.5), (1.2, 1.2, 3.0), 20.0) + box((-1.0, 3.0, 0.2), (1.0, 1.2, 0.4))
    with open(os.path.join(ROOT, "missions", "worlds", "warehouse.toml"), "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    corridor_world()
    warehouse_world()
    # Through the doorway, down the first aisle, round the middle shelf's end, back up the
    # second aisle, land.
    plan("warehouse", (0.0, 0.0), (8.0, -1.75), via=[(2.0, 1.9), (8.0, 1.75), (13.5, 1.75), (15.0, -1.75)])
    plan("forest_crossing", (0.0, 8.0), (0.0, -8.0))   # uav0 of the generated crossing world
    plan("corridor", (0.0, 6.0), (0.0, -6.0))
    plan("trap_escape", (0.0, 0.6), (0.0, -8.0))        # uav0 of the generated trap world
    # uav0 of a (0.7, 15) forest, the paper's densest, where its controller 1 stalls (issue #15)
    plan("dense_forest", (0.0, 8.0), (0.0, -8.0))
