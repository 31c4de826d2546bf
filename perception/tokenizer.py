"""A minimal reader of a Hugging Face ``tokenizer.json`` (byte-level BPE, as
Florence-2's BART tokenizer), without the ``tokenizers`` package.

It loads the BPE model's ``vocab`` (token → id) and the ``added_tokens``
(special tokens such as ``<s>``, ``</s>``, ``<loc_0>`` … ``<loc_999>``).
**Encoding is a greedy longest match over the vocabulary** of the byte-level
text (spaces become ``Ġ``), after splitting out added tokens; it does not
apply the BPE merge ranks, so for rare words it may choose a different (still
valid) segmentation than the reference tokenizer. That is enough for the fixed
task prompts this project sends. **Decoding** is exact: ids → tokens → bytes.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def bytes_to_unicode() -> dict[int, str]:
    """GPT-2's reversible byte → printable unicode character map."""
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(
        range(ord("®"), ord("ÿ") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, map(chr, cs), strict=True))


class TokenizerError(ValueError):
    """``tokenizer.json`` is missing, malformed, or a text cannot be encoded."""


@dataclass
class Tokenizer:
    """Token ↔ id maps of a byte-level BPE ``tokenizer.json``."""

    vocab: dict[str, int]
    added: dict[str, int] = field(default_factory=dict)
    bos_token: str = "<s>"
    eos_token: str = "</s>"
    pad_token: str = "<pad>"

    def __post_init__(self) -> None:
        self.id_to_token = {i: t for t, i in self.vocab.items()}
        self.id_to_token.update({i: t for t, i in self.added.items()})
        self._max_len = max((len(t) for t in self.vocab), default=1)
        self._byte_enc = bytes_to_unicode()
        self._byte_dec = {c: b for b, c in self._byte_enc.items()}
        specials = sorted(self.added, key=len, reverse=True)
        self._split = re.compile("(" + "|".join(map(re.escape, specials)) + ")") if specials \
            else None

    @classmethod
    def from_file(cls, path: str | Path) -> Tokenizer:
        """Read ``tokenizer.json`` (its ``model.vocab`` and ``added_tokens``)."""
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError as err:
            raise TokenizerError(f"{p}: tokenizer file not found") from err
        except json.JSONDecodeError as err:
            raise TokenizerError(f"{p}: not valid JSON ({err})") from err
        model = data.get("model") if isinstance(data, dict) else None
        if not isinstance(model, dict) or not isinstance(model.get("vocab"), dict):
            raise TokenizerError(f"{p}: expected a 'model' with a 'vocab' mapping")
        vocab = {str(k): int(v) for k, v in model["vocab"].items()}
        added = {str(t["content"]): int(t["id"]) for t in data.get("added_tokens", [])}
        return cls(vocab, added)

    def token_id(self, token: str) -> int:
        """Id of a token (added tokens first); ``KeyError`` naming it when unknown."""
        if token in self.added:
            return self.added[token]
        if token in self.vocab:
            return self.vocab[token]
        raise KeyError(f"token {token!r} is not in the tokenizer")

    @property
    def bos_id(self) -> int:
        return self.token_id(self.bos_token)

    @property
    def eos_id(self) -> int:
        return self.token_id(self.eos_token)

    def _encode_plain(self, text: str) -> list[int]:
        chars = "".join(self._byte_enc[b] for b in text.encode("utf-8"))
        ids, i = [], 0
        while i < len(chars):
            for j in range(min(len(chars), i + self._max_len), i, -1):
                tid = self.vocab.get(chars[i:j])
                if tid is not None:
                    ids.append(tid)
                    i = j
                    break
            else:
                raise TokenizerError(f"cannot encode {chars[i]!r} of {text!r}: not in the vocab")
        return ids

    def encode(self, text: str, add_special_tokens: bool = True) -> list[int]:
        """Ids of ``text``; with ``add_special_tokens`` framed as ``<s> … </s>``."""
        parts = self._split.split(text) if self._split else [text]
        ids: list[int] = []
        for part in parts:
            if not part:
                continue
            if part in self.added:
                ids.append(self.added[part])
            else:
                ids.extend(self._encode_plain(part))
        return [self.bos_id, *ids, self.eos_id] if add_special_tokens else ids

    def decode(self, ids: list[int], skip_special_tokens: bool = True) -> str:
        """Text of ``ids``; ``<s>``, ``</s>`` and ``<pad>`` are skipped, other added
        tokens (``<loc_k>``) are kept as their text."""
        skip = {self.bos_token, self.eos_token, self.pad_token} if skip_special_tokens else set()
        out: list[str] = []
        buf = bytearray()
        for i in ids:
            tok = self.id_to_token.get(int(i))
            if tok is None or tok in skip:
                continue
            if tok in self.added:
                if buf:
                    out.append(buf.decode("utf-8", errors="replace"))
                    buf = bytearray()
                out.append(tok)
            else:
                buf.extend(self._byte_dec.get(c, ord("?")) for c in tok)
        if buf:
            out.append(buf.decode("utf-8", errors="replace"))
        return "".join(out)
