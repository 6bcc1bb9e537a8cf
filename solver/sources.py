"""What every importance source type has: the protocol the solver and the pictures use.

The types (``cameras.Camera``, ``cameras.CameraPath``, ``scene.ViewVolume``,
``scene.ObjectImportance``) derive from ``ImportanceSource``, so that a new
type is written in one place: nothing else names the types.
"""
from __future__ import annotations

from typing import ClassVar


class ImportanceSource:
    """Base of the importance source types (frozen dataclasses with a ``name``).

    Attributes
    ----------
    kind : str
        Its ``type`` in a scene file and in stats.json.
    label : str
        How a chart names it.
    seen_field : str
        The field a SceneError names when its rays see nothing.
    makes_image : bool
        Its rays are the pixels of an image (a camera).
    seeded : bool
        Its rays are drawn with the solve's seed (an audience volume).
    over_area : bool
        Its sensor is a mean over surfaces' area (an object), not over rays.
    """

    kind: ClassVar[str]
    label: ClassVar[str]
    seen_field: ClassVar[str]
    makes_image: ClassVar[bool] = False
    seeded: ClassVar[bool] = False
    over_area: ClassVar[bool] = False

    def ray_budget(self, subpixels):
        """What it traces, for the memory budget before any ray is made.

        Parameters
        ----------
        subpixels : int
            A camera's rays per pixel are ``subpixels**2`` (``cameras.camera_rays``).

        Returns
        -------
        count : int
            What one frame is made of (a camera's pixels, a volume's viewers);
            0 for a source that casts no rays.
        rays : int
            The rays of one frame.
        frames : int
        noun : str
            What the count counts ("pixels", "viewers").
        setting : str
            The field that lowers it.
        """
        return 0, 0, 0, "rays", ""

    def sense(self, scene, trace, rng, pixel_rays):
        """Its frames, each with ``density(h)``, its direct importance S on the leaves.

        Parameters
        ----------
        scene : Scene
        trace : callable (origins (N, 3), directions (N, 3)) -> Hits
            Traces one set of its rays (``importance_sources.sensor_hits``).
        rng : numpy.random.Generator
            For random rays.
        pixel_rays : callable (Camera) -> (origins (N, 3), directions (N, 3))
            A camera's rays through its pixels' areas (``cameras.camera_rays``
            with the solve's subpixels and jitter).

        Returns
        -------
        list
            ``trace`` of each set of its rays, or a frame of its own for a
            source that casts none.
        """
        raise NotImplementedError(f"{type(self).__name__} does not say what it senses")

    def cameras(self):
        """The views it offers a picture: {name: Camera}, in order; none by default.

        Returns
        -------
        dict of str to Camera
        """
        return {}

    def overlay(self, size):
        """How a picture draws it, as plain geometry; None: it is not drawn.

        Parameters
        ----------
        size : float, m
            The scene's size (its bounding box diagonal): overlays scale with it.

        Returns
        -------
        overlays.Overlay or None
        """
        return None
