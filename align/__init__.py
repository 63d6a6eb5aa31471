"""crystalbox.align: the camera (pose, focal length, principal point, radial distortion)
from a photo of the box -- ``crystalbox align`` (docs/align.md).

API summary (import the submodules; nothing heavy is imported here)
-------------------------------------------------------------------
``api.load_model(scene, walls) -> (AlignModel, path, sha256)``
    the box and texture geometry of a scene file (through its photo scene), in the scene's
    world frame;
``api.align_photo(photo, model, out_json, ...) -> dict``
    the whole command: writes pose.json, the camera TOML and the overlay;
``core.detect_and_solve(image, model, ...) -> AlignResult``
    features found and camera solved, in memory (``result.camera``: :class:`camera.Camera`);
``model.AlignModel``
    box, walls and texture layout/placement; ``from_photo_scene`` (the photo scene of
    :mod:`crystalbox.calibrate.photo_scene`);
``camera.Camera``
    the OpenCV camera (``K``, ``dist``, ``R``, ``tvec``, ``centre``, ``project``,
    ``undistort_image``) and ``camera.mitsuba_sensor_params``;
``bare.render_bare(model, camera, ...)``
    a ray-cast image of the bare box (the photometric refinement uses it).
"""
