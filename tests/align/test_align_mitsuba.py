"""pose.json's Mitsuba sensor is the OpenCV camera (another implementation: Mitsuba 3)."""
import numpy as np

from align_synth import look_at_camera


def test_mitsuba_perspective_sensor_sees_points_where_opencv_projects_them():
    from crystalbox.jit import mitsuba
    mi = mitsuba("scalar_rgb")
    W, H = 160, 120
    # principal point 9 px left of and 7 px below the centre: a sign or half-pixel slip in
    # the offsets would show as an error of several pixels
    cam = look_at_camera([30, -200, 150], [0, 0, 0], 190.0, W, H, cx=70.3, cy=66.8)
    X = np.array([[10.0, 5.0, 3.0], [-20.0, 10.0, 0.0], [15.0, -8.0, 12.0]])
    q = cam.project(X)
    yy, xx = np.mgrid[0:H, 0:W]
    for k, x in enumerate(X):
        scene = mi.load_dict({
            "type": "scene", "integrator": {"type": "direct"},
            "sensor": cam.mitsuba_sensor(mi, spp=64),
            "ball": {"type": "sphere", "center": x.tolist(), "radius": 1.0,
                     "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 1.0}}}})
        img = np.array(mi.render(scene))[..., 0]
        centroid = np.array([(img * xx).sum(), (img * yy).sum()]) / img.sum()
        # a 1 mm ball's image centroid, pixel centres at integers as in OpenCV
        assert np.linalg.norm(centroid - q[k]) < 0.1, (centroid, q[k])
