"""Tiny stand-in ONNX graphs (onnx.helper, opset 17) with the real tensor names
and shapes of Florence-2 (onnx-community export) and of the three SAM2 export
families, plus a stand-in ``tokenizer.json``, so the real loading,
pre-processing, decoding (KV cache included) and post-processing code runs in
tests. No weights are downloaded; nothing here is a trained model.

* Florence-2: the decoder emits a planned token sequence — step k (the length
  of the decoder's past) gives ``target[k]`` — so the output carries
  ``phrase<loc_a><loc_b><loc_c><loc_d>`` groups. It checks the cache: when the
  encoder key/values fed at a later step are not those of step 0, EOS wins and
  the text is cut short.
* SAM2: the encoder's first feature channel is a "darkness" map of the image;
  the decoder returns three candidate masks inside the prompt box (dark pixels,
  the whole box, the non-dark pixels) and predicts the first's IoU high when
  the box holds many dark pixels (a cable) and the third's otherwise (a shelf).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from perception.tokenizer import bytes_to_unicode

OPSET = [helper.make_opsetid("", 17)]
D_MODEL, HEADS, HEAD_DIM, LAYERS, IMAGE_TOKENS = 768, 12, 64, 6, 577
WORDS = ["Loc", "ate", "Ġthe", "Ġphrases", "Ġin", "Ġcaption", ":", "Ġshelf", "Ġand",
         "Ġcables", "shelf", "cables", "cable", "Ġcable"]


def _save(graph: onnx.GraphProto, path: Path) -> None:
    model = helper.make_model(graph, opset_imports=OPSET, producer_name="cabletouch-standin")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def _const(name: str, array: np.ndarray) -> onnx.NodeProto:
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(array, name))


# ------------------------------------------------------------------ tokenizer --

def write_tokenizer(path: Path) -> dict[str, int]:
    """A byte-level BPE ``tokenizer.json``: specials, the 256 byte symbols, a few
    words, and ``<loc_0>`` … ``<loc_999>`` as added tokens. Returns token → id."""
    vocab = {"<s>": 0, "<pad>": 1, "</s>": 2, "<unk>": 3}
    for ch in bytes_to_unicode().values():
        vocab.setdefault(ch, len(vocab))
    for w in WORDS:
        vocab.setdefault(w, len(vocab))
    added = [{"id": vocab[t], "content": t, "special": True} for t in ("<s>", "<pad>", "</s>",
                                                                        "<unk>")]
    all_ids = dict(vocab)
    for k in range(1000):
        tid = len(all_ids)
        all_ids[f"<loc_{k}>"] = tid
        added.append({"id": tid, "content": f"<loc_{k}>", "special": True})
    doc = {"version": "1.0", "added_tokens": added,
           "model": {"type": "BPE", "vocab": vocab, "merges": []}}
    path.write_text(json.dumps(doc))
    return all_ids


# ------------------------------------------------------------------- florence --

def _vision_encoder(path: Path, rng: np.random.Generator) -> None:
    w = rng.normal(0, 0.1, (3, D_MODEL)).astype(np.float32)
    nodes = [
        helper.make_node("ReduceMean", ["pixel_values"], ["m"], axes=[2, 3], keepdims=0),
        _const("w", w),
        helper.make_node("MatMul", ["m", "w"], ["f"]),
        _const("ax1", np.array([1], np.int64)),
        helper.make_node("Unsqueeze", ["f", "ax1"], ["f1"]),
        helper.make_node("Shape", ["pixel_values"], ["b"], start=0, end=1),
        _const("tail", np.array([IMAGE_TOKENS, D_MODEL], np.int64)),
        helper.make_node("Concat", ["b", "tail"], ["shape"], axis=0),
        helper.make_node("Expand", ["f1", "shape"], ["image_features"]),
    ]
    g = helper.make_graph(
        nodes, "vision_encoder",
        [helper.make_tensor_value_info("pixel_values", TensorProto.FLOAT, ["B", 3, 768, 768])],
        [helper.make_tensor_value_info("image_features", TensorProto.FLOAT,
                                       ["B", IMAGE_TOKENS, D_MODEL])])
    _save(g, path)


def _embed_tokens(path: Path, vocab_size: int, rng: np.random.Generator) -> None:
    table = rng.normal(0, 0.02, (vocab_size, D_MODEL)).astype(np.float32)
    g = helper.make_graph(
        [_const("table", table), helper.make_node("Gather", ["table", "input_ids"],
                                                  ["inputs_embeds"], axis=0)],
        "embed_tokens",
        [helper.make_tensor_value_info("input_ids", TensorProto.INT64, ["B", "T"])],
        [helper.make_tensor_value_info("inputs_embeds", TensorProto.FLOAT, ["B", "T", D_MODEL])])
    _save(g, path)


def _encoder(path: Path) -> None:
    nodes = [
        helper.make_node("Cast", ["attention_mask"], ["mf"], to=TensorProto.FLOAT),
        _const("axm1", np.array([-1], np.int64)),
        helper.make_node("Unsqueeze", ["mf", "axm1"], ["m3"]),
        helper.make_node("Mul", ["inputs_embeds", "m3"], ["last_hidden_state"]),
    ]
    g = helper.make_graph(
        nodes, "encoder_model",
        [helper.make_tensor_value_info("inputs_embeds", TensorProto.FLOAT, ["B", "S", D_MODEL]),
         helper.make_tensor_value_info("attention_mask", TensorProto.INT64, ["B", "S"])],
        [helper.make_tensor_value_info("last_hidden_state", TensorProto.FLOAT,
                                       ["B", "S", D_MODEL])])
    _save(g, path)


def _decoder(path: Path, target: list[int], vocab_size: int, eos: int) -> None:
    kv = ["key", "value"]
    inputs = [
        helper.make_tensor_value_info("inputs_embeds", TensorProto.FLOAT, ["B", 1, D_MODEL]),
        helper.make_tensor_value_info("encoder_hidden_states", TensorProto.FLOAT,
                                      ["B", "S", D_MODEL]),
        helper.make_tensor_value_info("encoder_attention_mask", TensorProto.INT64, ["B", "S"]),
        helper.make_tensor_value_info("use_cache_branch", TensorProto.BOOL, [1]),
    ]
    outputs = [helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["B", 1, vocab_size])]
    nodes = [
        _const("shape_new", np.array([0, 1, HEADS, HEAD_DIM], np.int64)),
        helper.make_node("Reshape", ["inputs_embeds", "shape_new"], ["new4"]),
        helper.make_node("Transpose", ["new4"], ["new_kv"], perm=[0, 2, 1, 3]),
        _const("shape_enc", np.array([0, 0, HEADS, HEAD_DIM], np.int64)),
        helper.make_node("Reshape", ["encoder_hidden_states", "shape_enc"], ["enc4"]),
        helper.make_node("Transpose", ["enc4"], ["enc_kv"], perm=[0, 2, 1, 3]),
    ]
    then_nodes, else_nodes, then_out, else_out = [], [], [], []
    for i in range(LAYERS):
        for part in ("decoder", "encoder"):
            for k in kv:
                name = f"past_key_values.{i}.{part}.{k}"
                inputs.append(helper.make_tensor_value_info(
                    name, TensorProto.FLOAT, ["B", HEADS, f"past_{part}_len", HEAD_DIM]))
                present = f"present.{i}.{part}.{k}"
                outputs.append(helper.make_tensor_value_info(
                    present, TensorProto.FLOAT, ["B", HEADS, "T", HEAD_DIM]))
                if part == "decoder":
                    nodes.append(helper.make_node("Concat", [name, "new_kv"], [present], axis=2))
                else:
                    then_nodes.append(helper.make_node("Identity", [name], [present + "_t"]))
                    else_nodes.append(helper.make_node("Identity", ["enc_kv"], [present + "_e"]))
                    then_out.append(helper.make_tensor_value_info(present + "_t",
                                                                  TensorProto.FLOAT, None))
                    else_out.append(helper.make_tensor_value_info(present + "_e",
                                                                  TensorProto.FLOAT, None))
    enc_present = [f"present.{i}.encoder.{k}" for i in range(LAYERS) for k in kv]
    nodes.append(helper.make_node(
        "If", ["use_cache_branch"], enc_present,
        then_branch=helper.make_graph(then_nodes, "then", [], then_out),
        else_branch=helper.make_graph(else_nodes, "else", [], else_out)))
    tgt = np.asarray(target + [eos] * 4, np.int64)
    nodes += [
        helper.make_node("Shape", ["past_key_values.0.decoder.key"], ["pshape"]),
        _const("two", np.array(2, np.int64)),
        helper.make_node("Gather", ["pshape", "two"], ["step"], axis=0),
        _const("tgt", tgt),
        _const("last", np.array(len(tgt) - 1, np.int64)),
        helper.make_node("Min", ["step", "last"], ["step_c"]),
        helper.make_node("Gather", ["tgt", "step_c"], ["token0"], axis=0),
        _const("ax0t", np.array([0], np.int64)),
        helper.make_node("Unsqueeze", ["token0", "ax0t"], ["token"]),
        _const("depth", np.array(vocab_size, np.int64)),
        _const("onoff", np.array([0.0, 1.0], np.float32)),
        helper.make_node("OneHot", ["token", "depth", "onoff"], ["onehot"], axis=-1),
        # cache check: the encoder key fed now must be the one computed at step 0
        helper.make_node("ReduceSum", ["present.0.encoder.key"], ["s_used"], keepdims=0),
        helper.make_node("ReduceSum", ["enc_kv"], ["s_true"], keepdims=0),
        helper.make_node("Sub", ["s_used", "s_true"], ["diff"]),
        helper.make_node("Mul", ["diff", "diff"], ["d2"]),
        _const("k1000", np.array(1000.0, np.float32)),
        helper.make_node("Mul", ["d2", "k1000"], ["penalty"]),
        _const("eos_oh", np.eye(vocab_size, dtype=np.float32)[eos]),
        helper.make_node("Mul", ["eos_oh", "penalty"], ["eos_boost"]),
        helper.make_node("Add", ["onehot", "eos_boost"], ["row"]),
        helper.make_node("Shape", ["inputs_embeds"], ["b"], start=0, end=1),
        _const("tail", np.array([1, vocab_size], np.int64)),
        helper.make_node("Concat", ["b", "tail"], ["lshape"], axis=0),
        helper.make_node("Expand", ["row", "lshape"], ["logits"]),
    ]
    _save(helper.make_graph(nodes, "decoder_model_merged", inputs, outputs), path)


def build_florence(folder: Path, phrases: list[tuple[str, list[tuple[int, int, int, int]]]],
                   seed: int = 0) -> dict[str, int]:
    """Write the four Florence-2 stand-ins and ``tokenizer.json`` into ``folder``; the
    decoder answers ``phrase<loc_…>×4 …`` for each (phrase, [loc boxes])."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    ids = write_tokenizer(folder / "tokenizer.json")
    target = [ids["<s>"]]
    for phrase, boxes in phrases:
        target.append(ids[phrase])
        for box in boxes:
            target.extend(ids[f"<loc_{k}>"] for k in box)
    target.append(ids["</s>"])
    vocab_size = max(ids.values()) + 1
    _vision_encoder(folder / "vision_encoder.onnx", rng)
    _embed_tokens(folder / "embed_tokens.onnx", vocab_size, rng)
    _encoder(folder / "encoder_model.onnx")
    _decoder(folder / "decoder_model_merged.onnx", target, vocab_size, ids["</s>"])
    return ids


# ----------------------------------------------------------------------- sam2 --

SAM2_NAMES = {
    "samexporter": {"enc_in": "image", "feats": ["high_res_feats_0", "high_res_feats_1",
                                                 "image_embed"]},
    "onnxruntime": {"enc_in": "image", "feats": ["image_features_0", "image_features_1",
                                                 "image_embeddings"]},
    "onnx-community": {"enc_in": "pixel_values", "feats": ["image_embeddings.0",
                                                           "image_embeddings.1",
                                                           "image_embeddings.2"]},
}
_LUMA = np.array([0.299, 0.587, 0.114], np.float32)
_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
_STD = np.array([0.229, 0.224, 0.225], np.float32)


def _sam2_encoder(path: Path, family: str) -> None:
    names = SAM2_NAMES[family]
    nodes = []
    for feat, (pool, ch) in zip(names["feats"], [(4, 32), (8, 64), (16, 256)], strict=True):
        w = np.zeros((ch, 3, 1, 1), np.float32)
        w[0, :, 0, 0] = -_LUMA * _STD  # darkness = 0.5 - luminance of the de-normalised image
        b = np.zeros(ch, np.float32)
        b[0] = 0.5 - float(_LUMA @ _MEAN)
        nodes += [
            helper.make_node("AveragePool", [names["enc_in"]], [feat + "_p"],
                             kernel_shape=[pool, pool], strides=[pool, pool]),
            _const(feat + "_w", w), _const(feat + "_b", b),
            helper.make_node("Conv", [feat + "_p", feat + "_w", feat + "_b"], [feat]),
        ]
    sizes = [256, 128, 64]
    outs = [helper.make_tensor_value_info(f, TensorProto.FLOAT, [1, c, s, s])
            for f, c, s in zip(names["feats"], [32, 64, 256], sizes, strict=True)]
    g = helper.make_graph(nodes, "sam2_encoder", [helper.make_tensor_value_info(
        names["enc_in"], TensorProto.FLOAT, [1, 3, 1024, 1024])], outs)
    _save(g, path)


def _sam2_decoder(path: Path, family: str) -> None:
    names = SAM2_NAMES[family]
    f0, f1, f2 = names["feats"]
    inputs = [helper.make_tensor_value_info(f0, TensorProto.FLOAT, [1, 32, 256, 256]),
              helper.make_tensor_value_info(f1, TensorProto.FLOAT, [1, 64, 128, 128]),
              helper.make_tensor_value_info(f2, TensorProto.FLOAT, [1, 256, 64, 64])]
    grid = (np.arange(256, dtype=np.float32) + 0.5) * 4.0
    nodes = [_const("gx", grid.reshape(1, 1, 1, 256)), _const("gy", grid.reshape(1, 1, 256, 1)),
             _const("i0", np.array(0, np.int64)), _const("i1", np.array(1, np.int64)),
             _const("i2", np.array(2, np.int64)), _const("i3", np.array(3, np.int64)),
             _const("shape_n111", np.array([-1, 1, 1, 1], np.int64))]
    if family == "onnx-community":
        inputs.append(helper.make_tensor_value_info("input_boxes", TensorProto.FLOAT,
                                                    [1, "N", 4]))
        nodes.append(_const("ax0", np.array([0], np.int64)))
        nodes.append(helper.make_node("Squeeze", ["input_boxes", "ax0"], ["boxes"]))
        for name, idx in (("x0", "i0"), ("y0", "i1"), ("x1", "i2"), ("y1", "i3")):
            nodes.append(helper.make_node("Gather", ["boxes", idx], [name + "_"], axis=1))
    else:
        inputs += [helper.make_tensor_value_info("point_coords", TensorProto.FLOAT, ["N", "P", 2]),
                   helper.make_tensor_value_info("point_labels", TensorProto.FLOAT, ["N", "P"])]
        mask_in, has_in = (("mask_input", "has_mask_input") if family == "samexporter"
                           else ("input_masks", "has_input_masks"))
        inputs += [helper.make_tensor_value_info(mask_in, TensorProto.FLOAT, ["N", 1, 256, 256]),
                   helper.make_tensor_value_info(has_in, TensorProto.FLOAT, ["M"])]
        nodes += [helper.make_node("Gather", ["point_coords", "i0"], ["p0"], axis=1),
                  helper.make_node("Gather", ["point_coords", "i1"], ["p1"], axis=1)]
        for name, src, idx in (("x0", "p0", "i0"), ("y0", "p0", "i1"), ("x1", "p1", "i0"),
                               ("y1", "p1", "i1")):
            nodes.append(helper.make_node("Gather", [src, idx], [name + "_"], axis=1))
        if family == "onnxruntime":
            inputs.append(helper.make_tensor_value_info("original_image_size",
                                                        TensorProto.INT32, [2]))
    for name in ("x0", "y0", "x1", "y1"):
        nodes.append(helper.make_node("Reshape", [name + "_", "shape_n111"], [name]))
    nodes += [
        helper.make_node("Sub", ["gx", "x0"], ["a0"]),
        helper.make_node("Sub", ["x1", "gx"], ["a1"]),
        helper.make_node("Sub", ["gy", "y0"], ["a2"]),
        helper.make_node("Sub", ["y1", "gy"], ["a3"]),
        helper.make_node("Min", ["a0", "a1", "a2", "a3"], ["inside"]),
        _const("starts", np.array([0], np.int64)), _const("ends", np.array([1], np.int64)),
        _const("axes", np.array([1], np.int64)),
        helper.make_node("Slice", [f0, "starts", "ends", "axes"], ["dark"]),
        # the other features take part (multiplied by zero) so every input is used
        helper.make_node("ReduceSum", [f1], ["s1"], keepdims=0),
        helper.make_node("ReduceSum", [f2], ["s2"], keepdims=0),
        helper.make_node("Add", ["s1", "s2"], ["s12"]),
        _const("zero", np.array(0.0, np.float32)),
        helper.make_node("Mul", ["s12", "zero"], ["z"]),
        _const("k100", np.array(100.0, np.float32)),
        helper.make_node("Mul", ["dark", "k100"], ["dark_s"]),
        helper.make_node("Add", ["dark_s", "z"], ["dark_z"]),
        helper.make_node("Neg", ["dark_z"], ["light_z"]),
        helper.make_node("Min", ["inside", "dark_z"], ["m0"]),
        helper.make_node("Min", ["inside", "light_z"], ["m2"]),
        helper.make_node("Concat", ["m0", "inside", "m2"], ["low"], axis=1),
        helper.make_node("Sign", ["m0"], ["sg0"]), helper.make_node("Relu", ["sg0"], ["in0"]),
        helper.make_node("Sign", ["inside"], ["sgi"]), helper.make_node("Relu", ["sgi"], ["ini"]),
        _const("ax123", np.array([1, 2, 3], np.int64)),
        helper.make_node("ReduceSum", ["in0", "ax123"], ["n0"], keepdims=1),
        helper.make_node("ReduceSum", ["ini", "ax123"], ["ni"], keepdims=1),
        _const("one", np.array(1.0, np.float32)), _const("ten", np.array(10.0, np.float32)),
        helper.make_node("Max", ["ni", "one"], ["ni1"]),
        helper.make_node("Div", ["n0", "ni1"], ["frac"]),
        helper.make_node("Mul", ["frac", "ten"], ["f10"]),
        helper.make_node("Min", ["f10", "one"], ["s"]),
        helper.make_node("Sub", ["one", "s"], ["s_inv"]),
        _const("half", np.array(0.5, np.float32)),
        helper.make_node("Mul", ["s", "zero"], ["s0"]),
        helper.make_node("Add", ["s0", "half"], ["mid"]),
        helper.make_node("Concat", ["s", "mid", "s_inv"], ["iou4"], axis=1),
        _const("shape_n3", np.array([-1, 3], np.int64)),
        helper.make_node("Reshape", ["iou4", "shape_n3"], ["iou"]),
    ]
    if family == "samexporter":
        nodes += [helper.make_node("Identity", ["low"], ["masks"]),
                  helper.make_node("Identity", ["iou"], ["iou_predictions"])]
        outputs = [helper.make_tensor_value_info("masks", TensorProto.FLOAT, ["N", 3, 256, 256]),
                   helper.make_tensor_value_info("iou_predictions", TensorProto.FLOAT, ["N", 3])]
    elif family == "onnxruntime":
        nodes += [
            helper.make_node("Shape", ["low"], ["lshape"], start=0, end=2),
            helper.make_node("Cast", ["original_image_size"], ["osz"], to=TensorProto.INT64),
            helper.make_node("Concat", ["lshape", "osz"], ["sizes"], axis=0),
            helper.make_node("Resize", ["low", "", "", "sizes"], ["masks"], mode="linear"),
            helper.make_node("Identity", ["low"], ["low_res_masks"]),
            helper.make_node("Identity", ["iou"], ["iou_predictions"]),
        ]
        outputs = [helper.make_tensor_value_info("masks", TensorProto.FLOAT, ["N", 3, "H", "W"]),
                   helper.make_tensor_value_info("iou_predictions", TensorProto.FLOAT, ["N", 3]),
                   helper.make_tensor_value_info("low_res_masks", TensorProto.FLOAT,
                                                 ["N", 3, 256, 256])]
    else:
        nodes += [_const("ax0b", np.array([0], np.int64)),
                  helper.make_node("Unsqueeze", ["low", "ax0b"], ["pred_masks"]),
                  helper.make_node("Unsqueeze", ["iou", "ax0b"], ["iou_scores"])]
        outputs = [helper.make_tensor_value_info("iou_scores", TensorProto.FLOAT, [1, "N", 3]),
                   helper.make_tensor_value_info("pred_masks", TensorProto.FLOAT,
                                                 [1, "N", 3, 256, 256])]
    _save(helper.make_graph(nodes, "sam2_decoder", inputs, outputs), path)


def build_sam2(folder: Path, family: str = "samexporter") -> None:
    """Write ``sam2_encoder.onnx`` and ``sam2_decoder.onnx`` of one export family."""
    folder.mkdir(parents=True, exist_ok=True)
    _sam2_encoder(folder / "sam2_encoder.onnx", family)
    _sam2_decoder(folder / "sam2_decoder.onnx", family)
