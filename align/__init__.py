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
    features found and camera solved, in memory (``result.camera``: a
    :class:`crystalbox.camera.Camera`, ``K``, ``dist``, ``R``, ``t``, ``centre``,
    ``project``, ``undistort_image``, ``mitsuba_sensor``);
``model.AlignModel``
    box, walls and texture layout/placement; ``from_photo_scene`` (the photo scene of
    :mod:`crystalbox.calibrate.photo_scene`);
``solve``
    the solver: its parameters (``PARAM_NAMES``, ``params``, ``with_params``), PnP start
    and refinement;
``bare.render_bare(model, camera, ...)``
    a ray-cast image of the bare box (the photometric refinement uses it).
"""
