"""Stage 5: layer files."""

from .atomic import atomic_write, remove_temporaries
from .layers_json import result_to_dict, write_layers_json

__all__ = ["atomic_write", "remove_temporaries", "result_to_dict", "write_layers_json"]
