"""SAM2 box-prompted masks on onnxruntime, for the three export families.

The family is detected from the encoder's input and output names:

* ``samexporter`` — encoder ``image`` → ``high_res_feats_0``,
  ``high_res_feats_1``, ``image_embed``; decoder ``point_coords`` [N, P, 2],
  ``point_labels`` [N, P], ``mask_input`` [N, 1, 256, 256], ``has_mask_input``
  [1] → ``masks`` [N, 3, 256, 256] (logits), ``iou_predictions`` [N, 3].
* ``onnxruntime`` tools — encoder ``image`` → ``image_features_0``,
  ``image_features_1``, ``image_embeddings``; the decoder adds
  ``original_image_size`` int32 [2] and returns ``masks`` (at that size),
  ``iou_predictions``, ``low_res_masks``.
* ``onnx-community`` (transformers.js) — encoder ``pixel_values`` →
  ``image_embeddings.0/.1/.2``; decoder ``input_points``, ``input_labels``,
  ``input_boxes`` → ``iou_scores``, ``pred_masks``.

Decoder inputs named like encoder outputs get those outputs. Pre-processing:
RGB, plain resize to 1024 × 1024, /255, ImageNet mean/std, NCHW. A box is the
two points (x0, y0) label 2 and (x1, y1) label 3 in 1024-space. The mask with
the best predicted IoU is resized (bilinear) to the image and thresholded at 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from perception.florence import IMAGENET_MEAN, IMAGENET_STD
from perception.onnx_session import check_model_files, input_names, open_session, output_names

SAM2_FILES = ["sam2_encoder.onnx", "sam2_decoder.onnx"]
FAMILIES = ("samexporter", "onnxruntime", "onnx-community")


def preprocess_sam2(rgb: np.ndarray, size: int = 1024) -> np.ndarray:
    """RGB uint8 (H, W, 3) → float32 [1, 3, size, size], ImageNet-normalised."""
    img = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_LINEAR).astype(np.float32) / 255
    img = (img - IMAGENET_MEAN) / IMAGENET_STD
    return np.ascontiguousarray(img.transpose(2, 0, 1)[None])


def detect_family(encoder_inputs: list[str], encoder_outputs: list[str]) -> str:
    """Which SAM2 export family an encoder belongs to, from its tensor names."""
    if "pixel_values" in encoder_inputs:
        return "onnx-community"
    if "image" in encoder_inputs and "image_embed" in encoder_outputs:
        return "samexporter"
    if "image" in encoder_inputs and "image_embeddings" in encoder_outputs:
        return "onnxruntime"
    raise ValueError(f"unknown SAM2 export: encoder inputs {encoder_inputs}, "
                     f"outputs {encoder_outputs}")


def box_prompts(boxes: np.ndarray, width: int, height: int, size: int = 1024
                ) -> tuple[np.ndarray, np.ndarray]:
    """Point prompts (N, 2, 2) and labels (N, 2) of boxes (N, 4) in 1024-space."""
    b = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
    sx, sy = size / width, size / height
    coords = np.stack([b[:, [0, 1]] * [sx, sy], b[:, [2, 3]] * [sx, sy]], axis=1)
    labels = np.tile(np.array([2, 3], dtype=np.float32), (b.shape[0], 1))
    return coords.astype(np.float32), labels


@dataclass
class Sam2Predictor:
    """SAM2 encoder + decoder sessions; ``connect()`` opens them."""

    model_dir: str
    providers: list[str] = field(default_factory=lambda: ["CPUExecutionProvider"])
    encoder_file: str = SAM2_FILES[0]
    decoder_file: str = SAM2_FILES[1]
    threads: int | None = None

    def __post_init__(self) -> None:
        self._enc = None
        self._dec = None
        self.family: str | None = None

    def connect(self) -> None:
        enc_path, dec_path = check_model_files(self.model_dir,
                                               [self.encoder_file, self.decoder_file], "SAM2")
        self._enc = open_session(enc_path, self.providers, self.threads)
        self._dec = open_session(dec_path, self.providers, self.threads)
        self.family = detect_family(input_names(self._enc), output_names(self._enc))

    def close(self) -> None:
        self._enc = self._dec = None

    def masks_from_boxes(self, rgb: np.ndarray, boxes: np.ndarray) -> list[np.ndarray]:
        """One bool (H, W) mask per box (x0, y0, x1, y1) in pixels."""
        if self._enc is None:
            self.connect()
        h, w = rgb.shape[:2]
        b = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
        if b.shape[0] == 0:
            return []
        enc_in = input_names(self._enc)[0]
        enc_names = output_names(self._enc)
        feats = dict(zip(enc_names, self._enc.run(enc_names, {enc_in: preprocess_sam2(rgb)}),
                         strict=True))
        dec_in = input_names(self._dec)
        feed = {k: v for k, v in feats.items() if k in dec_in}
        coords, labels = box_prompts(b, w, h)
        n = b.shape[0]
        if self.family == "onnx-community":
            scale = np.array([1024 / w, 1024 / h, 1024 / w, 1024 / h], dtype=np.float32)
            extra = {"input_boxes": (b * scale)[None], "input_points": coords[None],
                     "input_labels": labels[None].astype(np.int64)}
        else:
            extra = {"point_coords": coords, "point_labels": labels,
                     "mask_input": np.zeros((n, 1, 256, 256), np.float32),
                     "has_mask_input": np.zeros(1, np.float32),
                     "input_masks": np.zeros((n, 1, 256, 256), np.float32),
                     "has_input_masks": np.zeros(n, np.float32),
                     "original_image_size": np.array([h, w], dtype=np.int32)}
        feed.update({k: v for k, v in extra.items() if k in dec_in})
        missing = [k for k in dec_in if k not in feed]
        if missing:
            raise ValueError(f"SAM2 decoder ({self.family}) needs inputs {missing} "
                             "that this code does not know how to fill")
        out_names = output_names(self._dec)
        out = dict(zip(out_names, self._dec.run(out_names, feed), strict=True))
        if self.family == "onnx-community":
            masks, ious = out["pred_masks"][0], out["iou_scores"][0]
        else:
            masks, ious = out["masks"], out["iou_predictions"]
        result = []
        for k in range(n):
            best = masks[k, int(np.argmax(ious[k]))].astype(np.float32)
            if best.shape != (h, w):
                best = cv2.resize(best, (w, h), interpolation=cv2.INTER_LINEAR)
            result.append(best > 0)
        return result
