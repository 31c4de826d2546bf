"""The foundation backend (Florence-2 grounding + SAM2) end to end on stand-in
ONNX graphs with the real tensor names (see onnx_standins.py)."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
from onnx_standins import build_florence, build_sam2
from synth_scenes import curve_px, make_scene

from perception.florence import GROUNDING_TEXT, FlorenceGrounder, parse_grounding
from perception.metrics import evaluate_reconstruction, mask_iou
from perception.onnx_session import ProviderFallbackWarning
from perception.pipeline import VisualParams, run_visual_pipeline
from perception.segment_foundation import FoundationSegmenter
from perception.segmentation import make_backend, segment
from perception.tokenizer import Tokenizer, TokenizerError


@pytest.fixture(scope="module")
def scene():
    return make_scene([curve_px("wave")], [(25, 25, 28)], seed=11)


def _loc_box(mask: np.ndarray, pad: int = 8) -> tuple[int, int, int, int]:
    h, w = mask.shape
    rows, cols = np.nonzero(mask)
    x0, x1 = cols.min() - pad, cols.max() + pad
    y0, y1 = rows.min() - pad, rows.max() + pad
    return (int(x0 * 1000 / w), int(y0 * 1000 / h), int(np.ceil(x1 * 1000 / w)),
            int(np.ceil(y1 * 1000 / h)))


@pytest.fixture(scope="module", params=["samexporter", "onnxruntime", "onnx-community"])
def model_dir(request, tmp_path_factory, scene):
    d = tmp_path_factory.mktemp(f"models-{request.param}")
    build_florence(d, [("shelf", [(0, 0, 999, 999)]), ("cables", [_loc_box(scene.cable_mask)])])
    build_sam2(d, request.param)
    return d, request.param


def test_foundation_segments_shelf_and_cables(model_dir, scene):
    d, family = model_dir
    backend = make_backend("foundation", model_dir=str(d))
    res = segment(scene.rgb, scene.depth_m, scene.K, "shelf and cables", backend)
    assert res.labels == ["shelf", "cables"]
    assert res.extra["sam2_family"] == family
    assert len(res.instance_masks) == 2 and res.boxes.shape == (2, 4)
    box = res.boxes[1]
    rows, cols = np.nonzero(scene.cable_mask)
    assert box[0] <= cols.min() and box[2] >= cols.max()
    assert box[1] <= rows.min() and box[3] >= rows.max()
    assert mask_iou(res.cable_mask, scene.cable_mask) >= 0.75
    assert mask_iou(res.support_mask, ~scene.cable_mask) >= 0.95


def test_pipeline_runs_on_the_foundation_backend(model_dir, scene):
    d, _ = model_dir
    backend = FoundationSegmenter(model_dir=str(d))
    res = run_visual_pipeline(scene.rgb, scene.depth_m, scene.K, scene.camera_pose,
                              VisualParams(), backend=backend)
    assert len(res.cables) == 1
    m = evaluate_reconstruction([res.cables[0].spline.samples], scene.centerlines_world)
    assert m["centerline_mean_m"] < 0.0015 and m["completeness"] > 0.95


def test_missing_model_files_name_the_folder_and_files(tmp_path, scene):
    with pytest.raises(FileNotFoundError, match=r"lacks vision_encoder.onnx.*tokenizer.json"):
        FoundationSegmenter(model_dir=str(tmp_path)).segment(scene.rgb, None, scene.K)
    build_florence(tmp_path, [("shelf", [(0, 0, 999, 999)])])
    with pytest.raises(FileNotFoundError, match=r"SAM2.*sam2_encoder.onnx, sam2_decoder.onnx"):
        FoundationSegmenter(model_dir=str(tmp_path)).segment(scene.rgb, None, scene.K)


def test_unavailable_execution_provider_is_reported(model_dir):
    d, _ = model_dir
    g = FlorenceGrounder(str(d), providers=["NoSuchExecutionProvider", "CPUExecutionProvider"])
    with pytest.warns(ProviderFallbackWarning, match="NoSuchExecutionProvider"):
        g.connect()


def test_decoder_standin_checks_the_encoder_cache(model_dir):
    """The stand-in emits EOS when fed encoder key/values that are not step 0's:
    the grounding test passing therefore shows the loop reuses the cache right."""
    d, _ = model_dir
    sess = ort.InferenceSession(str(d / "decoder_model_merged.onnx"))
    tok = Tokenizer.from_file(d / "tokenizer.json")
    rng = np.random.default_rng(0)
    hidden = rng.normal(size=(1, 5, 768)).astype(np.float32)
    feed = {"inputs_embeds": np.zeros((1, 1, 768), np.float32),
            "encoder_hidden_states": hidden, "encoder_attention_mask": np.ones((1, 5), np.int64),
            "use_cache_branch": np.array([True])}
    for i in range(6):
        for k in ("key", "value"):
            feed[f"past_key_values.{i}.decoder.{k}"] = np.zeros((1, 12, 1, 64), np.float32)
            feed[f"past_key_values.{i}.encoder.{k}"] = np.zeros((1, 12, 5, 64), np.float32)
    logits = sess.run(["logits"], feed)[0]
    assert int(np.argmax(logits[0, -1])) == tok.eos_id


def test_tokenizer_encodes_the_prompt_and_decodes_location_tokens(model_dir):
    d, _ = model_dir
    tok = Tokenizer.from_file(d / "tokenizer.json")
    text = GROUNDING_TEXT.format(prompt="shelf and cables")
    ids = tok.encode(text)
    assert ids[0] == tok.bos_id and ids[-1] == tok.eos_id
    assert tok.decode(ids) == text
    assert len(ids) <= 14  # whole words, not bytes
    loc = [tok.token_id("<loc_5>"), tok.token_id("<loc_999>")]
    assert tok.decode(tok.encode("cables", False) + loc) == "cables<loc_5><loc_999>"
    with pytest.raises(KeyError, match="loc_1000"):
        tok.token_id("<loc_1000>")


def test_tokenizer_file_errors(tmp_path):
    with pytest.raises(TokenizerError, match="not found"):
        Tokenizer.from_file(tmp_path / "tokenizer.json")
    (tmp_path / "bad.json").write_text('{"model": {}}')
    with pytest.raises(TokenizerError, match="'vocab'"):
        Tokenizer.from_file(tmp_path / "bad.json")


def test_parse_grounding_maps_location_tokens_to_pixels():
    g = parse_grounding("shelf<loc_0><loc_0><loc_999><loc_999>cables<loc_100><loc_200>"
                        "<loc_300><loc_400><loc_500><loc_600><loc_700><loc_800>", 1000, 500)
    assert g.labels == ["shelf", "cables", "cables"]
    np.testing.assert_allclose(g.boxes[0], [0.5, 0.25, 999.5, 499.75])
    np.testing.assert_allclose(g.boxes[2], [500.5, 300.25, 700.5, 400.25])
