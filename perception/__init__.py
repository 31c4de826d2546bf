"""Perception: pure computation on numpy / open3d (no I/O, no py_trees, no hardware).

Visual pipeline (Algorithm 1 of the seed up to the endpoints), one module per stage:

* :mod:`perception.segmentation` — ``SegmentationResult`` and the backend interface;
  :mod:`perception.segmenters` — ``segment(rgb, depth_m, K, prompt, backend)`` and the
  backend registry by name (``classical`` in :mod:`perception.segment_classical`,
  ``foundation`` in :mod:`perception.segment_foundation` with :mod:`perception.florence`,
  :mod:`perception.sam2`, :mod:`perception.tokenizer`, :mod:`perception.generation`,
  :mod:`perception.onnx_session`).
* :mod:`perception.masks` — binarise, blur, contour removal.
* :mod:`perception.plane` — ``Plane`` and the RANSAC ``fit_plane``.
* :mod:`perception.clustering` — HDBSCAN colour clusters (``paper`` mode's partition).
* :mod:`perception.instances` — ``default`` mode's cable instances by topology on the
  skeleton of all cable pixels, gaps bridged only on evidence, over/under at crossings;
  :mod:`perception.instance_metrics` scores 2-D instances against labels.
* :mod:`perception.segment_photo` — cables in a photo without depth (colour cue).
* :mod:`perception.skeleton`, :mod:`perception.skeleton_graph` — skeletons and their
  crossing-aware tracing into ordered chains; :mod:`perception.free_tips` cuts a chain's
  tip in plain view back to the cable's cut (``default`` mode, with depth).
* :mod:`perception.deprojection` — pixels to world points (depth, or ray ∩ plane).
* :mod:`perception.cloud` — voxel downsampling, close-point merging, projection.
* :mod:`perception.ordering` — ``detect_endpoints`` (``paper`` / ``default``).
* :mod:`perception.spline` — ``fit_bspline``.
* :mod:`perception.metrics` — ICP RMSE, centreline distances, completeness, topology, IoU.
* :mod:`perception.pipeline` — ``run_visual_pipeline`` returning every intermediate.

Tactile processing lives in :mod:`perception.tactile`, exploration geometry in
:mod:`perception.exploration`.
"""
