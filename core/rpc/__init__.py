"""RPC00B models: evaluation (:mod:`.model`), file I/O (:mod:`.io`), fitting (:mod:`.fit`)."""

from .model import RPCModel, rpc_terms

__all__ = ["RPCModel", "rpc_terms"]
