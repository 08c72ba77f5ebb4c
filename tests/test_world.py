import numpy as np
import pytest

from skydodge.geometry import body_to_world
from skydodge.sim.camera import CameraConfig, PinholeCamera
from skydodge.sim.encounters import (
    CPA,
    GeneratorConfig,
    OwnshipInit,
    generate_suite,
    spec_from_cpa,
)
from skydodge.sim.intruders import CATALOGUE, IntruderKind
from skydodge.sim.shapes import projected_area
from skydodge.sim.volumes import MANNED_NMAC
from skydodge.sim.world import EncounterWorld, segment_closest


def fly_unequipped(specs, dt=0.1):
    world = EncounterWorld(PinholeCamera(), dt=dt)
    world.reset(specs)
    while not world.finished.all():
        world.step(world.mission_heading, np.zeros(len(specs)))
    return world


def test_unequipped_encounters_pass_at_the_designed_miss_distance():
    config = GeneratorConfig(manoeuvre_probability=0.0)
    suite = generate_suite("miss", 150, seed=11, config=config)
    world = fly_unequipped(suite.encounters)
    designed_h = np.array([spec.cpa.horizontal_miss_m for spec in suite.encounters])
    designed_v = np.array([abs(spec.cpa.vertical_miss_m) for spec in suite.encounters])
    np.testing.assert_allclose(world.min_horizontal, designed_h, atol=1.0)
    np.testing.assert_allclose(world.min_vertical, designed_v, atol=1.0)
    expected_nmac = np.array([spec.nmac_unequipped for spec in suite.encounters])
    np.testing.assert_array_equal(world.nmac, expected_nmac)


def test_a_pass_between_two_frames_is_not_missed():
    # Head-on at 85 m/s closing, dead centre: frames 0.5 s apart straddle the collision.
    cpa = CPA(time_s=10.25, horizontal_miss_m=0.0, vertical_miss_m=0.0, relative_heading_deg=180.0)
    spec = spec_from_cpa("fast", OwnshipInit(), IntruderKind.FIXED_WING, 60.0, cpa)
    world = fly_unequipped([spec], dt=0.5)
    assert world.min_separation[0] == pytest.approx(0.0, abs=1e-6)
    assert world.collision[0] and world.nmac[0]


def test_segment_closest_point():
    closest = segment_closest(np.array([[-5.0, 2.0]]), np.array([[5.0, 2.0]]))
    np.testing.assert_allclose(closest, [[0.0, 2.0]])
    np.testing.assert_allclose(
        segment_closest(np.array([[1.0, 1.0]]), np.array([[3.0, 1.0]])), [[1.0, 1.0]]
    )


def test_obstacle_state_matches_projection_and_area():
    cpa = CPA(time_s=20.0, horizontal_miss_m=20.0, vertical_miss_m=5.0, relative_heading_deg=180)
    spec = spec_from_cpa("h", OwnshipInit(), IntruderKind.FIXED_WING, 30.0, cpa)
    camera = PinholeCamera(CameraConfig())
    world = EncounterWorld(camera)
    world.reset([spec])
    obstacle = world.observe()
    # The kinematic ownship flies level at its trim pitch; check against the pinhole directly.
    camera_position, camera_to_world = world.camera_pose()
    uv, depth = camera.project(world.intruder_position[:, None], camera_position, camera_to_world)
    assert obstacle.u[0] == pytest.approx(uv[0, 0, 0]) and obstacle.v[0] == pytest.approx(
        uv[0, 0, 1]
    )
    # 5 m above at 1.1 km is 0.26° up, less than the 2° trim pitch: below the image centre.
    assert obstacle.v[0] > 0
    direction = -(world.intruder_position[0] - camera_position[0])
    direction /= np.linalg.norm(direction)
    body = world.intruder_attitude()[0].T @ direction
    area = CATALOGUE[IntruderKind.FIXED_WING].area.area(body[None])[0]
    assert obstacle.pixels[0] == pytest.approx(area * (camera.focal_px / depth[0, 0]) ** 2)
    assert area < sum(projected_area(p, body) for p in CATALOGUE[IntruderKind.FIXED_WING].shape())
    assert obstacle.visible[0]


def test_receding_intruder_leaves_the_image_and_nmac_needs_both_separations():
    cpa = CPA(
        time_s=10.0,
        horizontal_miss_m=MANNED_NMAC.horizontal_m - 20,
        vertical_miss_m=40.0,
        relative_heading_deg=180.0,
    )
    spec = spec_from_cpa("above", OwnshipInit(), IntruderKind.MULTIROTOR, 10.0, cpa)
    world = fly_unequipped([spec])
    assert not world.nmac[0]  # inside 500 ft horizontally but 40 m above
    assert world.seen[0] and not world.obstacle.visible[0] and world.range_rate[0] > 0


def test_segment_enters_cylinder_exactly():
    from skydodge.sim.world import segment_enters_cylinder

    start = np.array(
        [
            [-200.0, 100.0, 0.0],  # passes 100 m abeam, level: inside
            [-200.0, 160.0, 0.0],  # passes 160 m abeam: outside
            [-200.0, 0.0, 40.0],  # overhead pass 40 m below: outside
            [-200.0, 0.0, -60.0],  # climbs through the disc while crossing it: inside
            [-400.0, 0.0, 0.0],  # stops 248 m short: outside
            [10.0, 10.0, 10.0],  # starts inside, does not move: inside
            [-200.0, 0.0, 29.0],  # 29 m below, sinking away: too low once within 500 ft
        ]
    )
    end = np.array(
        [
            [200.0, 100.0, 0.0],
            [200.0, 160.0, 0.0],
            [200.0, 0.0, 40.0],
            [200.0, 0.0, 60.0],
            [-300.0, 0.0, 0.0],
            [10.0, 10.0, 10.0],
            [200.0, 0.0, 60.0],
        ]
    )
    expected = [True, False, False, True, False, True, False]
    np.testing.assert_array_equal(segment_enters_cylinder(start, end, 152.4, 30.48), expected)


def test_intruder_body_vectors_match_the_attitude_matrices():
    config = GeneratorConfig(manoeuvre_probability=1.0)
    specs = generate_suite("turns", 20, seed=4, config=config).encounters
    world = EncounterWorld(PinholeCamera())
    world.reset(specs)
    for _ in range(200):
        world.step(world.mission_heading, np.zeros(len(specs)))
    vectors = np.random.default_rng(0).normal(size=(len(specs), 3))
    attitude = world.intruder_attitude()
    assert np.any(world.track.bank(world.time) != 0)  # some are turning now
    expected = np.einsum("nji,nj->ni", attitude, vectors)
    got = world.track.to_body(vectors, world.intruder_heading, world.time)
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_reset_rows_restarts_only_those_rows():
    drone = GeneratorConfig(intruders=[IntruderKind.MULTIROTOR], manoeuvre_probability=0.0)
    specs = generate_suite("d", 3, seed=5, config=drone).encounters
    bird = generate_suite(
        "b", 1, seed=6, config=GeneratorConfig(intruders=[IntruderKind.BIRD])
    ).encounters[0]
    world = EncounterWorld(PinholeCamera())
    world.reset(specs)
    for _ in range(30):
        world.step(world.mission_heading, np.zeros(3))
    before = world.ownship.state.position.copy()
    world.reset_rows(np.array([1]), [bird])  # a bird weaves: the weave arrays must widen
    np.testing.assert_allclose(world.time, [3.0, 0.0, 3.0])
    np.testing.assert_array_equal(world.ownship.state.position[[0, 2]], before[[0, 2]])
    assert world.track.weave_amplitude.shape[1] == len(bird.intruder.weave_amplitude_m)
    fresh = EncounterWorld(PinholeCamera())
    fresh.reset([bird])
    np.testing.assert_allclose(world.intruder_position[1], fresh.intruder_position[0])
    np.testing.assert_allclose(world.obstacle.pixels[1], fresh.obstacle.pixels[0])
    for _ in range(10):
        world.step(world.mission_heading, np.zeros(3))
        fresh.step(fresh.mission_heading, np.zeros(1))
    np.testing.assert_allclose(world.intruder_position[1], fresh.intruder_position[0])


def test_shape_area_is_the_silhouette_of_the_union():
    from skydodge.sim.shapes import ShapeArea, bounding_radius, silhouette_hits

    directions = np.random.default_rng(3).normal(size=(20, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for kind in IntruderKind:
        shape = CATALOGUE[kind].shape()
        area = ShapeArea(shape)
        expected_sum = sum(projected_area(primitive, directions) for primitive in shape)
        np.testing.assert_allclose(area.primitive_sum(directions), expected_sum, rtol=1e-12)
        # A fine silhouette of the union, independent of the ratio table's grid.
        resolution = 400
        hits = silhouette_hits(shape, directions, resolution).any(axis=1).sum(axis=1)
        union = hits * (2 * bounding_radius(shape) / resolution) ** 2
        np.testing.assert_allclose(area.area(directions), union, rtol=0.06)


def test_silhouette_of_single_primitives_matches_the_closed_form():
    from skydodge.sim.shapes import Primitive, bounding_radius, rotation_about, silhouette_hits

    directions = np.random.default_rng(4).normal(size=(10, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for primitive in (
        Primitive("box", [0.1, 0, 0], [0.5, 0.2, 0.1], rotation_about("z", 0.4)),
        Primitive("ellipsoid", [0, 0.1, 0], [0.5, 0.2, 0.1], rotation_about("x", 1)),
    ):
        hits = silhouette_hits([primitive], directions, 300)[:, 0].sum(axis=1)
        area = hits * (2 * bounding_radius([primitive]) / 300) ** 2
        np.testing.assert_allclose(area, projected_area(primitive, directions), rtol=0.02)


def test_shipped_silhouette_tables_are_current():
    from skydodge.sim.intruders import shipped_silhouettes
    from skydodge.sim.shapes import shape_fingerprint, union_ratio_table

    tables = shipped_silhouettes()
    shape = CATALOGUE[IntruderKind.MULTIROTOR].shape()
    assert str(tables["multirotor_fingerprint"]) == shape_fingerprint(shape)
    np.testing.assert_allclose(tables["multirotor_ratio"], union_ratio_table(shape))


def test_a_stale_silhouette_table_is_a_clear_error(monkeypatch):
    from skydodge.errors import SimError
    from skydodge.sim import intruders

    stale = dict(intruders.shipped_silhouettes()) | {"bird_fingerprint": "0" * 16}
    monkeypatch.setattr(intruders, "shipped_silhouettes", lambda: stale)
    fresh = intruders.IntruderType(IntruderKind.BIRD, (8.0, 18.0), 1.5, 3.0, 0.5)
    with pytest.raises(SimError, match=r"skydodge sim silhouettes"):
        _ = fresh.area


@pytest.mark.parametrize(
    "kind, yaw",
    [(IntruderKind.FIXED_WING, 2.8), (IntruderKind.MULTIROTOR, 0.3), (IntruderKind.BIRD, 1.9)],
)
def test_true_obstacle_size_matches_the_rendered_coverage(kind, yaw):
    from skydodge.sim.render import IntruderPose, RenderConfig, Renderer, Scene

    camera = PinholeCamera()
    renderer = Renderer(camera, RenderConfig(), seed=0)
    size = CATALOGUE[kind].size
    shape = CATALOGUE[kind].shape()
    for distance in (6 * size, 12 * size):
        for elevation in (-0.05, 0.0, 0.1):
            offset = distance * np.array([1.0, 0.2, -elevation])
            attitude = body_to_world(0.0, 0.0, yaw)
            truth = renderer.render(
                Scene(
                    np.array([0, 0, -300.0]),
                    np.eye(3),
                    [IntruderPose(offset + np.array([0.0, 0.0, -300.0]), attitude, shape)],
                )
            )[1]
            direction = attitude.T @ (-offset / np.linalg.norm(offset))
            analytic = CATALOGUE[kind].area.area(direction[None])[0]
            expected = analytic * (camera.focal_px / offset[0]) ** 2
            assert expected == pytest.approx(truth.area_px, rel=0.12)
