"""Florence-2 phrase grounding on onnxruntime (onnx-community export, no torch).

Four graphs and the tokenizer, from one model folder: ``vision_encoder.onnx``
(``pixel_values`` [B, 3, 768, 768] → ``image_features`` [B, 577, D]),
``embed_tokens.onnx`` (``input_ids`` → ``inputs_embeds``),
``encoder_model.onnx`` (``inputs_embeds``, ``attention_mask`` →
``last_hidden_state``), ``decoder_model_merged.onnx`` (``inputs_embeds``
[B, 1, D], ``encoder_hidden_states``, ``encoder_attention_mask``,
``use_cache_branch``, ``past_key_values.{i}.{decoder,encoder}.{key,value}``
→ ``logits``, ``present.*``) and ``tokenizer.json``.

Pre-processing: RGB, bicubic resize to 768 × 768, /255, ImageNet mean/std,
NCHW. The task ``<CAPTION_TO_PHRASE_GROUNDING>`` becomes the text "Locate the
phrases in the caption: {prompt}". The encoder sees the image features
followed by the prompt embeddings (all-ones attention mask). Greedy decoding
starts from token 2, forces BOS 0 at step 0 and stops at EOS 2; step 0 runs
with ``use_cache_branch = False`` and empty past tensors, and the encoder
key/values of step 0 are reused at every later step. The output text's
``phrase<loc_a><loc_b><loc_c><loc_d>`` groups become boxes: a location token k
maps to pixel (k + 0.5) · W / 1000 (x) or · H / 1000 (y).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import cv2
import numpy as np

from perception.onnx_session import check_model_files, input_names, open_session
from perception.tokenizer import Tokenizer

FLORENCE_FILES = ["vision_encoder.onnx", "embed_tokens.onnx", "encoder_model.onnx",
                  "decoder_model_merged.onnx", "tokenizer.json"]
GROUNDING_TEXT = "Locate the phrases in the caption: {prompt}"
IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)
_GROUP = re.compile(r"([^<]*?)((?:<loc_\d+>){4,})")
_LOC = re.compile(r"<loc_(\d+)>")


@dataclass(frozen=True)
class Grounding:
    """Phrases and their boxes (x0, y0, x1, y1) in pixels of the original image."""

    labels: list[str]
    boxes: np.ndarray  # (N, 4)
    text: str = ""


def preprocess_florence(rgb: np.ndarray, size: int = 768) -> np.ndarray:
    """RGB uint8 (H, W, 3) → float32 [1, 3, size, size], ImageNet-normalised."""
    img = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_CUBIC).astype(np.float32) / 255
    img = (img - IMAGENET_MEAN) / IMAGENET_STD
    return np.ascontiguousarray(img.transpose(2, 0, 1)[None])


def parse_grounding(text: str, width: int, height: int) -> Grounding:
    """Boxes of ``phrase<loc_a><loc_b><loc_c><loc_d>`` groups (several quadruples
    after one phrase give several boxes of that phrase)."""
    labels, boxes = [], []
    for phrase, locs in _GROUP.findall(text):
        ks = [int(k) for k in _LOC.findall(locs)]
        for q in range(len(ks) // 4):
            a, b, c, d = ks[4 * q: 4 * q + 4]
            boxes.append([(a + 0.5) * width / 1000, (b + 0.5) * height / 1000,
                          (c + 0.5) * width / 1000, (d + 0.5) * height / 1000])
            labels.append(phrase.strip())
    return Grounding(labels, np.asarray(boxes, dtype=np.float64).reshape(-1, 4), text)


@dataclass
class FlorenceGrounder:
    """Florence-2 ``<CAPTION_TO_PHRASE_GROUNDING>`` on onnxruntime. ``connect()``
    opens the sessions (the constructor does no I/O)."""

    model_dir: str
    providers: list[str] = field(default_factory=lambda: ["CPUExecutionProvider"])
    max_new_tokens: int = 256
    decoder_start_token_id: int = 2
    threads: int | None = None

    def __post_init__(self) -> None:
        self._sessions: dict | None = None
        self.tokenizer: Tokenizer | None = None

    @property
    def connected(self) -> bool:
        return self._sessions is not None

    def connect(self) -> None:
        """Open the four sessions and read the tokenizer (errors name missing files)."""
        paths = check_model_files(self.model_dir, FLORENCE_FILES, "Florence-2")
        names = ["vision", "embed", "encoder", "decoder"]
        self._sessions = {n: open_session(p, self.providers, self.threads)
                          for n, p in zip(names, paths[:4], strict=True)}
        self.tokenizer = Tokenizer.from_file(paths[4])
        dec = self._sessions["decoder"]
        self._past_inputs = [i for i in dec.get_inputs() if i.name.startswith("past_key_values.")]
        self._dec_outputs = [o.name for o in dec.get_outputs()]

    def close(self) -> None:
        self._sessions = None

    def _past_shape(self, meta, batch: int) -> tuple[int, int, int, int]:
        shape = list(meta.shape)
        heads = shape[1] if isinstance(shape[1], int) else 12
        head_dim = shape[3] if isinstance(shape[3], int) else 64
        return (batch, heads, 0, head_dim)

    def ground(self, rgb: np.ndarray, prompt: str) -> Grounding:
        """Boxes of the phrases of ``prompt`` found in ``rgb``."""
        if not self.connected:
            self.connect()
        s, tok = self._sessions, self.tokenizer
        h, w = rgb.shape[:2]
        image_features = s["vision"].run(["image_features"], {
            "pixel_values": preprocess_florence(rgb)})[0]
        ids = np.asarray([tok.encode(GROUNDING_TEXT.format(prompt=prompt))], dtype=np.int64)
        text_embeds = s["embed"].run(["inputs_embeds"], {"input_ids": ids})[0]
        enc_in = np.concatenate([image_features, text_embeds.astype(image_features.dtype)], axis=1)
        mask = np.ones(enc_in.shape[:2], dtype=np.int64)
        hidden = s["encoder"].run(["last_hidden_state"], {"inputs_embeds": enc_in,
                                                          "attention_mask": mask})[0]
        generated = self._greedy(hidden, mask)
        return parse_grounding(tok.decode(generated), w, h)

    def _greedy(self, hidden: np.ndarray, mask: np.ndarray) -> list[int]:
        s, tok = self._sessions, self.tokenizer
        dec = s["decoder"]
        dec_inputs = set(input_names(dec))
        batch = hidden.shape[0]
        past = {m.name: np.zeros(self._past_shape(m, batch), dtype=np.float32)
                for m in self._past_inputs}
        token = self.decoder_start_token_id
        out: list[int] = []
        eos = tok.eos_id
        for step in range(self.max_new_tokens):
            emb = s["embed"].run(["inputs_embeds"], {
                "input_ids": np.array([[token]], dtype=np.int64)})[0]
            feed = {"inputs_embeds": emb.astype(np.float32), "encoder_hidden_states": hidden,
                    "encoder_attention_mask": mask,
                    "use_cache_branch": np.array([step > 0], dtype=bool), **past}
            feed = {k: v for k, v in feed.items() if k in dec_inputs}
            results = dict(zip(self._dec_outputs, dec.run(self._dec_outputs, feed), strict=True))
            logits = results["logits"]
            token = tok.bos_id if step == 0 else int(np.argmax(logits[0, -1]))
            for name in past:
                present = name.replace("past_key_values.", "present.")
                if ".decoder." in name or step == 0:  # encoder key/values: from step 0 only
                    past[name] = results[present]
            if token == eos:
                break
            out.append(token)
        return out
