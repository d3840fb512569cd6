"""The proximity companion's geometry (tools/proximity.py): what it tells the bridge of
cylinders and boxes, checked against hand-worked cases."""
import math
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import proximity  # noqa: E402

# A wall 2 m north across the way, 0.2 m thick, with a 1.4 m door from east 0.8 to 2.2.
WALL_WEST = (2.0, -3.0, 2.2, 0.8)
WALL_EAST = (2.0, 2.2, 2.2, 3.0)


def test_a_box_is_seen_at_its_nearest_face_edge_or_corner_and_not_from_inside():
    assert proximity.closest_of((0.0, 0.0, -2.5), WALL_WEST) == pytest.approx([2.0, 0.0, 0.0])
    # Beyond the wall's end: its corner.
    assert proximity.closest_of((0.0, 2.0, -2.5), WALL_WEST) == pytest.approx([2.0, -1.2, 0.0])
    # Behind it: the far face.
    assert proximity.closest_of((3.0, 0.0, -2.5), WALL_WEST) == pytest.approx([-0.8, 0.0, 0.0])
    assert proximity.closest_of((2.1, 0.0, -2.5), WALL_WEST) is None
    # In range only (the paper's 2 m), each obstacle by its index.
    obstacles = [(5.0, 5.0, 0.15), WALL_WEST, WALL_EAST]
    seen = proximity.closest_points((0.5, 1.5, -2.5), obstacles, 2.0)
    assert [i for i, _ in seen] == [1, 2]
    assert seen[0][1] == pytest.approx([1.5, -0.7, 0.0])
    assert seen[1][1] == pytest.approx([1.5, 0.7, 0.0])


def test_rays_meet_the_box_where_they_enter_it_and_pass_through_the_door():
    obstacles = [WALL_WEST, WALL_EAST]
    assert proximity.ray_distance((0.0, 0.0, 0.0), 0.0, obstacles) == pytest.approx(2.0)
    # From the origin towards the door's middle (35.5 degrees east of north): east 1.43 to
    # 1.57 m across the wall's thickness, inside the door: it misses both.
    assert proximity.ray_distance((0.0, 0.0, 0.0), math.atan2(1.5, 2.1), obstacles) is None
    # Straight north through the door's middle.
    assert proximity.ray_distance((0.0, 1.5, 0.0), 0.0, obstacles) is None
    # Along the wall's line from the door: the east wall's end face 0.7 m away.
    assert proximity.ray_distance((2.1, 1.5, 0.0), math.radians(90.0), obstacles) == pytest.approx(0.7)
    # Pointing away, or starting inside: nothing.
    assert proximity.ray_distance((0.0, 0.0, 0.0), math.pi, obstacles) is None
    assert proximity.ray_to_box((2.1, 0.0, 0.0), 1.0, 0.0, WALL_WEST) is None
    # The cylinder's ray is unchanged: the surface 0.15 m before its axis.
    assert proximity.ray_distance((0.0, 0.05, 0.0), 0.0, [(2.0, 0.05, 0.15)]) == pytest.approx(1.85)


def test_the_scan_shows_the_wall_and_the_door_as_a_gap():
    # Facing north from 1 m before the door's west jamb: sector 0 (ahead) meets the wall 1 m
    # away; the sectors looking through the door (16.7 to 54.8 degrees east: the near face's
    # west jamb, the far face's east one) see nothing within 2 m.
    d = proximity.scan((1.0, 0.5, -2.5), 0.0, [WALL_WEST, WALL_EAST], 10, 200)
    assert len(d) == proximity.SECTORS
    assert d[0] == 100
    assert all(d[i] == 201 for i in range(4, 11)) and d[3] == 104, d[:20]
    # Clockwise: sector 18 (east) sees nothing, sector 54 (west) nothing within 2 m either.
    assert d[18] == 201 and d[54] == 201
    # Every reading of a hit is the ray's length to the wall, in cm.
    for i, cm in enumerate(d):
        if cm <= 200:
            t = proximity.ray_distance((1.0, 0.5, -2.5), math.radians(5.0 * i), [WALL_WEST, WALL_EAST])
            assert cm == max(10, round(t * 100))


def test_a_bad_box_is_refused(capsys):
    for bad in ("1,2,3", "0,0,0,1", "0,nan,1,1", "a,b,c,d"):
        with pytest.raises(SystemExit):
            proximity.main(["--autopilot", "udpin:127.0.0.1:0", "--to", "same", "--box", bad])
        assert "--box" in capsys.readouterr().err
