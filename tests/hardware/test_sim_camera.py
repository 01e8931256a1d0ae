"""SimCamera: depth in metres along the optical axis, consistent K / T_base_camera, seeded noise, no arm in view at home."""
import numpy as np

from hardware.sim import ObjectSpec, SceneSpec, SimWorkcell
from tests.hardware.helpers import BOX_XY

BOX_TOP = 0.044  # m, the box model's height at scale 1


def _project(frame, point_base):
    T_camera_base = np.linalg.inv(frame.T_base_camera)
    p = T_camera_base[:3, :3] @ point_base + T_camera_base[:3, 3]
    uvw = frame.K @ p
    return uvw[:2] / uvw[2], p[2]


def test_depth_at_a_box_matches_its_height(box_cell):
    frame = box_cell.robot.camera.capture()
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    (u, v), z = _project(frame, np.array([BOX_XY[0], BOX_XY[1], BOX_TOP]))
    u, v = int(round(u)), int(round(v))
    assert box_cell.segmentation()[v, u] == 0
    camera_height = frame.T_base_camera[2, 3]
    assert abs(frame.depth[v, u] - (camera_height - BOX_TOP)) < 0.002
    assert abs(z - frame.depth[v, u]) < 0.002
    table_pixel = np.argwhere(box_cell.segmentation() == -1)[0]
    assert abs(frame.depth[table_pixel[0], table_pixel[1]] - camera_height) < 0.002


def test_noisy_depth_stays_within_the_noise_model_and_is_seeded():
    spec = SceneSpec("one-box", 0, (ObjectSpec("box", (BOX_XY[0], BOX_XY[1], None)),))
    frames = []
    for seed in (5, 5, 6):
        with SimWorkcell(spec, seed=seed, camera_size=(224, 224)) as cell:
            frames.append(cell.robot.camera.capture())
            clean = cell.camera.render()[1]
    noisy = frames[0].depth
    assert noisy.shape == (224, 224)
    holes = noisy == 0.0
    assert 0 < holes.sum() < 0.01 * noisy.size
    sigma = cell.camera.sigma_at_1m * clean[~holes] ** 2
    residual = np.abs(noisy[~holes] - clean[~holes])
    assert np.all(residual < 6.0 * sigma)
    assert residual.mean() > 0.3 * sigma.mean()  # noise really is there
    assert np.array_equal(frames[0].depth, frames[1].depth)
    assert not np.array_equal(frames[0].depth, frames[2].depth)


def test_camera_pose_is_top_down_in_the_optical_convention(box_cell):
    frame = box_cell.robot.camera.capture()
    R = frame.T_base_camera[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-9)  # optical axis looks straight down
    assert frame.stamp == box_cell.robot.now()
    assert frame.K[0, 0] == frame.K[1, 1]


def test_arm_at_home_does_not_occlude_the_image(box_cell):
    bodies = box_cell.camera.render()[2]
    assert not np.any(bodies == box_cell.robot_id)


def test_k_and_pose_project_an_off_centre_object_onto_its_pixels():
    xy = (0.15, -0.33)
    spec = SceneSpec("off-centre", 0, (ObjectSpec("box", (xy[0], xy[1], None)),))
    with SimWorkcell(spec, depth_noise=False) as cell:
        frame = cell.robot.camera.capture()
        (u, v), z = _project(frame, np.array([xy[0], xy[1], BOX_TOP]))
        pixels = cell.visible_pixels(cell.objects[0])
        on_top = np.abs(frame.depth[pixels[:, 1], pixels[:, 0]] - z) < 0.003  # the side faces are visible too
        centroid = pixels[on_top].mean(axis=0)
        assert np.linalg.norm(centroid - [u, v]) < 1.0
        assert abs(frame.depth[int(round(v)), int(round(u))] - z) < 0.002


def test_a_randomised_world_without_depth_noise_gives_the_renderers_exact_depth():
    """depth_noise=False turns off the randomised world's stereo sensor model as it does the plain camera's noise."""
    from hardware.sim.randomised import WorldVariation

    variation = WorldVariation.draw(3)
    exact = {}
    for noise in (False, True):
        with SimWorkcell(scene="single", seed=3, depth_noise=noise, variation=variation) as cell:
            _, rendered, _ = cell.robot.camera.render()
            exact[noise] = (cell.robot.camera.capture().depth, rendered)
    np.testing.assert_array_equal(exact[False][0], exact[False][1])
    assert (exact[True][0] != exact[True][1]).mean() > 0.01  # the sensor model's faults are there with noise on


def test_a_peek_sees_the_next_capture_without_drawing_its_noise():
    """The evaluation's detection check peeks, so a category trial's cycle sees the frames a click trial sees."""
    from hardware.sim.randomised import WorldVariation

    with SimWorkcell(scene="single", seed=3, variation=WorldVariation.draw(3)) as cell:
        camera = cell.robot.camera
        peeked = camera.peek()
        first, second = camera.capture(), camera.capture()
    np.testing.assert_array_equal(peeked.depth, first.depth)
    assert not np.array_equal(first.depth, second.depth)  # a capture does draw new noise
