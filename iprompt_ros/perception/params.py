"""Perception parameters: the camera and the detector model, declared once.

Values in ``config/harvester_sim.yaml`` (groups ``camera`` and ``detector`` of harvester_sim_node,
which renders and detects) and read by the in-process evaluation from the same file. Every figure
of the detector model names its source in its description; docs/perception.md gives them in full.
"""

from __future__ import annotations

from dataclasses import dataclass

from iprompt_ros.config.declarations import param, validate
from iprompt_ros.errors import ParameterError

#: What the planner is given: the simulation's ground truth, a rendered camera through the
#: detector model, or the truth with Gaussian errors (``noise``).
SOURCES = ('truth', 'camera', 'noise')


@dataclass(frozen=True)
class CameraParams:
    """A simulated RGB-D camera on the robot, rendered headless by pybullet's TinyRenderer.

    A frame is rendered for each detection (harvester_sim_node's ``detection_rate``) when
    ``detector.source`` is ``camera``, and only then.
    """

    positions: tuple[float, ...] = param('Each view\'s optical centre in the robot frame, x y z '
                                         'per view (m): one camera per view, or one camera '
                                         'moved between them', -2.0, 2.0)
    look_at: tuple[float, ...] = param('The point each view\'s optical axis passes through, x y '
                                       'z per view, robot frame (m)', -2.0, 2.0)
    width: int = param('Image width (px); render time grows with the pixels filled (TinyRenderer: '
                       '3.4 ms at 160x120, 11 ms at 320x240, 61 ms at 640x480; for the detector '
                       'only the fruits\' window is rendered)', 16, 1920)
    height: int = param('Image height (px)', 12, 1080)
    horizontal_fov: float = param('Horizontal field of view (degrees); an Intel RealSense D435 '
                                  'colour imager has 69', 10.0, 170.0)
    near: float = param('Nearest depth rendered (m)', 0.01, 1.0)
    far: float = param('Farthest depth rendered (m); beyond it a pixel has no depth', 0.1, 20.0)
    publish_images: bool = param('Publish each view\'s colour and depth images and CameraInfo '
                                 '(camera_<k>/color/image_raw, camera_<k>/depth/image_raw, '
                                 'camera_<k>/color/camera_info) and its optical frame on '
                                 '/tf_static, rendering a frame per detection even when '
                                 'detector.source is not camera')

    def __post_init__(self) -> None:
        validate(self, 'camera')
        if len(self.positions) % 3 or len(self.positions) != len(self.look_at) or not (
                self.positions):
            raise ParameterError('camera.positions and camera.look_at must hold x y z per view, '
                                 f'as many of each: got {len(self.positions)} and '
                                 f'{len(self.look_at)} values')


@dataclass(frozen=True)
class DetectorParams:
    """What a detector makes of a frame, or of the truth: the error model the planner faces.

    ``source`` picks it: ``truth``, ``camera`` (rendered, visible pixels only, depth from the
    visible surface with range-dependent noise) or ``noise`` (the truth with Gaussian errors, a
    model without a camera).
    """

    source: str = param('What the planner is given: truth, camera (rendered frames through the '
                        'detector model) or noise (the truth with the noise_* errors)',
                        choices=SOURCES)
    seed: int = param('Seed of the detector\'s random errors (the same seed, the same errors)', 0,
                      2 ** 31 - 1)
    min_visible_pixels: int = param('A fruit with fewer visible pixels is not detected (a Mask '
                                    'R-CNN or YOLO mask needs some; at 320x240 and 0.35 m a whole '
                                    'strawberry covers about 250)', 1, 100000)
    depth_noise: float = param('Depth error of the visible surface at 0 m, one sigma (m)', 0.0,
                               0.1)
    depth_noise_quadratic: float = param('Growth of the depth error with the square of the range, '
                                         'one sigma (m per m^2): stereo depth error grows with '
                                         'z^2 (z^2 dp / (f b))', 0.0, 1.0)
    lateral_noise: float = param('Error of the fruit\'s image position, one sigma (px): the '
                                 'mask\'s edge', 0.0, 50.0)
    persistent_error: float = param('A fruit\'s own error, the same in every frame, one sigma per '
                                    'axis (m): the detector\'s bias on that fruit (shape, colour, '
                                    'calyx)', 0.0, 0.1)
    centre: str = param('sphere: the centre fitted to the visible surface with the known fruit '
                        'radius; surface: the visible surface\'s centroid (biased along the ray '
                        'by up to a radius, and towards the visible part)',
                        choices=('sphere', 'surface'))
    miss_probability: float = param('A visible fruit is missed in a frame with this probability '
                                    '(field recall is about 0.8, occlusion included)', 0.0, 1.0)
    ripeness_error: float = param('Probability that a detection\'s ripeness is wrong in a frame '
                                  '(ripeness is about 95 % right)', 0.0, 1.0)
    noise_sigma: float = param('source noise: Gaussian error per axis in every frame, one sigma '
                               '(m)', 0.0, 0.5)
    noise_persistent: float = param('source noise: a fruit\'s own error per axis, the same in '
                                    'every frame, one sigma (m)', 0.0, 0.5)
    noise_drop: float = param('source noise: probability a fruit is missing from a frame', 0.0,
                              1.0)

    def __post_init__(self) -> None:
        validate(self, 'detector')
