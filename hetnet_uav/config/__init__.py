"""Structured configs (Hydra ConfigStore dataclasses) and their validation.

Every default number lives in ``conf/`` (YAML); the dataclasses here give types and
allowed ranges. :func:`compose` builds a validated config outside a Hydra app.
"""

from .compose import compose, conf_dir, one_line_error
from .errors import UserError
from .root import RootConfig, register_configs
from .validate import ConfigError, validate_config

__all__ = ["compose", "conf_dir", "one_line_error", "RootConfig", "register_configs", "ConfigError", "validate_config", "UserError"]
