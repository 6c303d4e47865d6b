"""Cache keys: a short hash of the config values that determine a stage's output."""

from __future__ import annotations

import hashlib
import json

from omegaconf import DictConfig, OmegaConf


def config_key(*parts) -> str:
    """12-hex-digit key of JSON-serialisable parts (DictConfigs are resolved first)."""
    plain = [OmegaConf.to_container(p, resolve=True) if isinstance(p, DictConfig) else p for p in parts]
    blob = json.dumps(plain, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]
