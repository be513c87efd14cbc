"""Compile the policy's ONNX graph to C: const tables and one allocation-free step ``obs -> logits, action``.

The graphs :func:`~wmpc_fmi.rl.onnx_export.export_onnx` writes are small feed-forward networks (the
observation normalisation ``Mul, Add, Min, Max``, then ``Gemm`` layers with ``Relu`` (fitted Q) or ``Tanh``
(PPO), then ``ArgMax``). :func:`read_policy_graph` walks the nodes in the graph's order with the ``onnx``
package and lowers each to a block of C over fixed-size buffers; an op outside :data:`SUPPORTED_OPS`, a
shape it cannot handle or a dtype other than float is a :class:`PolicyCompileError` naming the node.
:func:`generate_policy_c` writes ``wmpc_policy_net.h`` / ``wmpc_policy_net.c`` from the templates
``controller_export/templates/wmpc_policy_net.{h,c}.in``, with the catalog hash and size from the ONNX
metadata (``wmpc.catalog_hash``, ``wmpc.n_actions``) compiled in.

Hand-written because no maintained ONNX-to-C compiler fits: onnx2c and similar projects emit a file per
graph but not the metadata, the catalog check or this project's test harness, and TVM/IREE bring a
runtime and toolchain far larger than a three-layer MLP.

Two layers load a compiled network from Python (:func:`build_policy_library`): :class:`PolicyNetLibrary`
mirrors the C symbols of ``wmpc_policy_net.h``, :class:`CompiledPolicy` offers ``reset``/``step``/``run``/
``close`` like :class:`~wmpc_fmi.rl.onnx_policy.OnnxPolicy` (SI input).
"""

from __future__ import annotations

import ctypes as C
import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.build import compile_shared_library, source_hash
from ..common.clib import bind_library
from ..errors import BuildError, MissingExtraError
from ..mpc.catalog import Catalog
from ..rl.observation import ObservationError, PolicyError, check_observation
from ..rl.onnx_export import INPUT_NAME, OUTPUT_NAMES

log = logging.getLogger(__name__)

#: ONNX ops the compiler lowers (everything the project's PPO and fitted-Q exports contain, and the few
#: equivalent forms another exporter writes for the same layers)
SUPPORTED_OPS = ("Mul", "Add", "Sub", "Div", "Min", "Max", "Gemm", "MatMul", "Relu", "Tanh", "Sigmoid", "Cast",
                 "Flatten", "Identity", "Constant", "ArgMax", "Unsqueeze", "Concat", "ReduceMean")
NET_HEADER, NET_SOURCE = "wmpc_policy_net.h", "wmpc_policy_net.c"
LIB_NAME = "libwmpc_policy_py.so"
#: flags of the Python build (also what the package Makefile uses, with -std=c99 -Wall -Wextra -Werror)
CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-std=c99", "-Wall", "-Wextra", "-Werror")
_BINARY = {"Add": "+", "Sub": "-", "Mul": "*", "Div": "/"}
_UNARY = {"Relu": "({x} > 0.0f ? {x} : 0.0f)", "Tanh": "(float)tanh((double){x})",
          "Sigmoid": "(float)(1.0 / (1.0 + exp(-(double){x})))"}


class PolicyCompileError(PolicyError):
    """The ONNX graph cannot be compiled to C (unsupported op, shape or dtype, inconsistent metadata).
    The message names the file and the node."""


@dataclass
class PolicyGraph:
    """The lowered graph: what :func:`generate_policy_c` writes.

    Attributes:
        name: the ONNX file's name (no folder: artefacts carry no machine paths). sha256: of its bytes.
        obs_dim, n_actions: input and output sizes. metadata: the ``wmpc.*`` metadata.
        catalog_hash: SHA-256 hex of the catalog it was trained for. tables: C name -> float32 array.
        blocks: C code, one string per ONNX node. slot_size, n_slots: work buffers. logits_ref: the C
        expression of the logits buffer. ops: the op types of the graph's nodes, in order.
    """

    name: str
    sha256: str
    obs_dim: int
    n_actions: int
    metadata: dict
    catalog_hash: str
    tables: dict = field(default_factory=dict)
    blocks: list = field(default_factory=list)
    slot_size: int = 1
    n_slots: int = 1
    logits_ref: str = ""
    select_last_index: int = 0
    ops: list = field(default_factory=list)

    @property
    def catalog_hash32(self) -> int:
        return int(self.catalog_hash[:8], 16)

    @property
    def learner(self) -> str:
        return self.metadata.get("wmpc.learner", "unknown")


# ------------------------------------------------------------------------------------------ lowering


@dataclass
class _Run:
    """A runtime tensor: ``(1, n)`` floats in work slot ``slot`` (or the observation itself)."""

    n: int
    slot: int | None  # None: the observation argument
    users: int = 0

    @property
    def ref(self) -> str:
        return "obs" if self.slot is None else f"work[{self.slot}]"


class _Lowering:
    def __init__(self, path: Path, model):
        self.path, self.model = path, model
        self.const: dict[str, np.ndarray] = {}
        self.run: dict[str, _Run] = {}
        self.tables: dict[str, np.ndarray] = {}
        self.table_of: dict[str, str] = {}
        self.blocks: list[str] = []
        self.free: list[int] = []
        self.n_slots = 0
        self.slot_size = 1
        self.remaining: dict[str, int] = {}
        self.canon: dict[str, str] = {}  # alias (Identity, Cast, Flatten output) -> the tensor it shares a buffer with
        self.iconst: dict[str, np.ndarray] = {}  # integer constants (axes of Unsqueeze / ReduceMean)
        self.unsqueezed: set[str] = set()  # (1, 1, n) views of (1, n) tensors, only to be stacked by Concat
        # a Concat over axis 0 of unsqueezed tensors: (members, their buffers' tensors); only ReduceMean reads it
        self.stacks: dict[str, tuple[list, list]] = {}
        self.protected: set[str] = set()  # tensors whose buffer lives to the end (the logits)
        self.action_name: str | None = None
        self.action_of: str | None = None
        self.select_last_index = 0

    def fail(self, node, msg: str):
        where = f"node {node.name or '?'} ({node.op_type})" if node is not None else "graph"
        raise PolicyCompileError(f"{self.path}: {where}: {msg}")

    # -- buffers
    def alloc(self, n: int) -> _Run:
        slot = self.free.pop() if self.free else self._new_slot()
        self.slot_size = max(self.slot_size, n)
        return _Run(n, slot)

    def _new_slot(self) -> int:
        self.n_slots += 1
        return self.n_slots - 1

    def release(self, names):
        for raw in names:
            if raw in self.stacks:  # a stack holds the buffers of its members
                self.release(self.stacks[raw][1])
                continue
            name = self.canon.get(raw, raw)
            if name in self.remaining:
                self.remaining[name] -= 1
                if self.remaining[name] == 0 and name in self.run and self.run[name].slot is not None \
                        and name not in self.protected:
                    self.free.append(self.run[name].slot)

    def produced(self, name: str, value: _Run) -> None:
        self.run[name] = value
        if name in {o.name for o in self.model.graph.output}:
            self.protected.add(self.canon.get(name, name))

    def table(self, name: str, *, transpose: bool = False) -> str:
        """The C name of constant ``name`` (emitted once; ``transpose``: a 2-D one as its transpose)."""
        key = (name, transpose)
        if key not in self.table_of:
            cname = "c_" + "".join(ch if ch.isalnum() else "_" for ch in name).strip("_") + ("_t" if transpose else "")
            while cname in self.tables:
                cname += "_"
            value = self.const[name].astype(np.float32)
            self.tables[cname] = np.ascontiguousarray(value.T) if transpose else value
            self.table_of[key] = cname
        return self.table_of[key]

    # -- inputs of a node
    def arg(self, node, name: str):
        if name == self.action_name:
            self.fail(node, f"uses the action {name!r} (an integer); only the logits can be computed on")
        if name in self.run:
            return self.run[name]
        if name in self.const:
            return self.const[name]
        self.fail(node, f"input {name!r} is neither the observation, a constant nor an earlier node's output")

    def vector_const(self, node, name: str, n: int) -> tuple[str, bool]:
        """C name of a constant broadcast against a ``(1, n)`` tensor, and whether it is a scalar."""
        c = self.const[name]
        if c.size == 1 and c.ndim <= 2:
            return self.table(name), True
        if c.shape in ((n,), (1, n)):
            return self.table(name), False
        self.fail(node, f"constant {name!r} of shape {c.shape} does not broadcast against (1, {n})")

    # -- nodes
    def lower(self, node):
        op = node.op_type
        if node.domain not in ("", "ai.onnx"):
            self.fail(node, f"op domain {node.domain!r} is not supported; supported: the default domain's "
                            f"{', '.join(SUPPORTED_OPS)}")
        if op not in SUPPORTED_OPS:
            self.fail(node, f"op {op} is not supported by the C compiler; supported: {', '.join(SUPPORTED_OPS)}")
        attrs = {a.name: _attr(a) for a in node.attribute}
        ins = [i for i in node.input if i]
        if op == "Constant":
            if "value" not in attrs:
                self.fail(node, f"Constant without a tensor 'value' (attributes {sorted(attrs)})")
            if attrs["value"].data_type == _INT64:
                from onnx import numpy_helper

                self.iconst[node.output[0]] = numpy_helper.to_array(attrs["value"]).astype(np.int64)
                return
            self.const[node.output[0]] = _float_array(self, node, attrs["value"])
            return
        if all(i in self.const for i in ins) and op != "ArgMax":
            self.const[node.output[0]] = self.fold(node, op, ins, attrs)
            return
        getattr(self, f"_{op.lower()}", self._elementwise)(node, op, ins, attrs)
        self.release(ins)

    def fold(self, node, op, ins, attrs):
        """A node of constants only, evaluated here in float32."""
        v = [self.const[i].astype(np.float32) for i in ins]
        if op in _BINARY:
            return {"Add": np.add, "Sub": np.subtract, "Mul": np.multiply, "Div": np.divide}[op](v[0], v[1])
        if op in ("Min", "Max"):
            return (np.minimum if op == "Min" else np.maximum).reduce(np.broadcast_arrays(*v))
        if op in ("Identity", "Cast", "Flatten"):
            if op == "Cast":
                self._check_cast(node, attrs)
            return v[0]
        self.fail(node, "a node with only constant inputs of this op is not supported")

    def _check_cast(self, node, attrs):
        import onnx

        if attrs.get("to") != onnx.TensorProto.FLOAT:
            self.fail(node, f"Cast to {attrs.get('to')} is not supported (only to float, type 1)")

    def _identity(self, node, op, ins, attrs):
        x = self.arg(node, ins[0])
        if not isinstance(x, _Run):
            self.fail(node, "expects a runtime tensor")
        self.alias(node, x, ins[0])

    def alias(self, node, x: _Run, src: str):
        out = node.output[0]
        root = self.canon.get(src, src)
        self.canon[out] = root
        # the buffer of the source lives as long as the alias is used
        self.remaining[root] = self.remaining.get(root, 0) + self.remaining.pop(out, 0)
        self.produced(out, x)

    def _cast(self, node, op, ins, attrs):
        self._check_cast(node, attrs)
        self._identity(node, op, ins, attrs)

    def _flatten(self, node, op, ins, attrs):
        if attrs.get("axis", 1) != 1:
            self.fail(node, f"Flatten axis={attrs.get('axis')} is not supported (only 1 on (batch, n))")
        self._identity(node, op, ins, attrs)

    def _elementwise(self, node, op, ins, attrs):
        """Add/Sub/Mul/Div (two inputs), Min/Max (two or more), Relu/Tanh/Sigmoid (one)."""
        args = [self.arg(node, i) for i in ins]
        runs = [a for a in args if isinstance(a, _Run)]
        n = runs[0].n
        if any(r.n != n for r in runs):
            self.fail(node, f"inputs of lengths {[r.n for r in runs]} (only equal lengths or constants)")
        if op in _UNARY:
            if len(args) != 1:
                self.fail(node, f"{op} with {len(args)} inputs")
            y = self.alloc(n)
            expr = _UNARY[op].format(x=f"{args[0].ref}[i]")
        else:
            if (op in _BINARY and len(args) != 2) or len(args) < 2:
                self.fail(node, f"{op} with {len(args)} inputs")
            terms = []
            for name, a in zip(ins, args):
                if isinstance(a, _Run):
                    terms.append(f"{a.ref}[i]")
                else:
                    cname, scalar = self.vector_const(node, name, n)
                    terms.append(f"{cname}[0]" if scalar else f"{cname}[i]")
            y = self.alloc(n)
            if op in _BINARY:
                expr = f"{terms[0]} {_BINARY[op]} {terms[1]}"
            else:  # Min / Max, left to right (no NaN reaches them: the step refuses non-finite input)
                cmp = "<" if op == "Min" else ">"
                expr = terms[0]
                for t in terms[1:]:
                    expr = f"({t} {cmp} {expr} ? {t} : {expr})"
        self.produced(node.output[0], y)
        self.emit(node, f"for (int i = 0; i < {n}; i++) {y.ref}[i] = {expr};")

    def axes(self, node, ins, attrs) -> list[int]:
        """The ``axes`` of an Unsqueeze / ReduceMean: an attribute (opset < 13 / 18) or an integer constant."""
        if "axes" in attrs:
            return [int(a) for a in attrs["axes"]]
        if len(ins) > 1 and ins[1] in self.iconst:
            return [int(a) for a in self.iconst[ins[1]].ravel()]
        self.fail(node, "needs its axes as an attribute or an integer constant")

    # The ensemble of fitted Q (rl.q_policy, members > 1) exports its mean as Unsqueeze(axis 0) of each member's
    # (1, n) scores, Concat(axis 0) and ReduceMean(axis 0, keepdims 0): lowered here as that pattern only (an
    # element-wise mean of the members), not as general tensors of rank 3.
    def _unsqueeze(self, node, op, ins, attrs):
        x = self.arg(node, ins[0])
        if not isinstance(x, _Run) or self.axes(node, ins, attrs) != [0]:
            self.fail(node, "only Unsqueeze(axes=[0]) of a (1, n) runtime tensor, stacked by a Concat, is supported")
        self.alias(node, x, ins[0])
        self.unsqueezed.add(node.output[0])

    def _concat(self, node, op, ins, attrs):
        if attrs.get("axis") != 0 or not ins or any(i not in self.unsqueezed for i in ins):
            self.fail(node, "only Concat(axis=0) of Unsqueeze(axes=[0]) outputs (an ensemble's scores) is supported")
        members = [self.run[i] for i in ins]
        if len({m.n for m in members}) != 1:
            self.fail(node, f"members of lengths {[m.n for m in members]}")
        roots = [self.canon.get(i, i) for i in ins]
        uses = self.remaining.pop(node.output[0], 0)
        for r in roots:  # every member's buffer lives as long as the stack is read
            self.remaining[r] = self.remaining.get(r, 0) + uses
        self.stacks[node.output[0]] = (members, roots)

    def _reducemean(self, node, op, ins, attrs):
        if ins[0] not in self.stacks or self.axes(node, ins, attrs) != [0] or attrs.get("keepdims", 1) != 0:
            self.fail(node, "only ReduceMean(axes=[0], keepdims=0) of a Concat of members is supported")
        members, _ = self.stacks[ins[0]]
        n, m = members[0].n, len(members)
        y = self.alloc(n)
        self.produced(node.output[0], y)
        total = " + ".join(f"(double){r.ref}[i]" for r in members)
        self.emit(node, f"for (int i = 0; i < {n}; i++) {y.ref}[i] = (float)(({total}) / {float(m)!r});")

    def _matmul(self, node, op, ins, attrs):
        self._dense(node, ins[0], ins[1], None, trans_b=0, alpha=1.0, beta=1.0)

    def _gemm(self, node, op, ins, attrs):
        if attrs.get("transA", 0):
            self.fail(node, "Gemm with transA=1 is not supported")
        self._dense(node, ins[0], ins[1], ins[2] if len(ins) > 2 else None, trans_b=attrs.get("transB", 0),
                    alpha=attrs.get("alpha", 1.0), beta=attrs.get("beta", 1.0))

    def _dense(self, node, a, b, c, *, trans_b: int, alpha: float, beta: float):
        x = self.arg(node, a)
        if not isinstance(x, _Run):
            self.fail(node, "the first input must be a runtime tensor")
        if b not in self.const:
            self.fail(node, f"the weight {b!r} must be a constant (a product of two runtime tensors is not supported)")
        w = self.const[b]
        if w.ndim != 2:
            self.fail(node, f"weight {b!r} of shape {w.shape} (2-D expected)")
        n_out, k = (w.shape[0], w.shape[1]) if trans_b else (w.shape[1], w.shape[0])
        if k != x.n:
            self.fail(node, f"weight {b!r} of shape {w.shape} (transB={trans_b}) does not take an input of {x.n}")
        # the weights as [output][input] rows (an untransposed B is transposed here), so every output is a
        # dot product over contiguous memory
        wt = self.table(b) if trans_b else self.table(b, transpose=True)
        bias = ""
        if c is not None:
            if c not in self.const:
                self.fail(node, f"the bias {c!r} must be a constant")
            ct, scalar = self.vector_const(node, c, n_out)
            cterm = f"(double){ct}[{'0' if scalar else 'o'}]"
            bias = f" + {cterm}" if beta == 1.0 else f" + {float(beta)!r} * {cterm}"
        scale = "acc" if alpha == 1.0 else f"{float(alpha)!r} * acc"
        y = self.alloc(n_out)
        self.produced(node.output[0], y)
        # four partial sums in double: independent chains the compiler can pipeline and vectorise without
        # reassociating anything (-ffp-contract=off, no fast-math)
        self.emit(node, f"for (int o = 0; o < {n_out}; o++) {{\n"
                        f"        const float *w = {wt} + (size_t)o * {k};\n"
                        f"        double a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0;\n"
                        f"        int j = 0;\n"
                        f"        for (; j + 4 <= {k}; j += 4) {{\n"
                        f"            a0 += (double)w[j] * (double){x.ref}[j];\n"
                        f"            a1 += (double)w[j + 1] * (double){x.ref}[j + 1];\n"
                        f"            a2 += (double)w[j + 2] * (double){x.ref}[j + 2];\n"
                        f"            a3 += (double)w[j + 3] * (double){x.ref}[j + 3];\n"
                        f"        }}\n"
                        f"        for (; j < {k}; j++) a0 += (double)w[j] * (double){x.ref}[j];\n"
                        f"        double acc = (a0 + a1) + (a2 + a3);\n"
                        f"        {y.ref}[o] = (float)({scale}{bias});\n"
                        f"    }}")

    def _argmax(self, node, op, ins, attrs):
        x = self.arg(node, ins[0])
        if not isinstance(x, _Run):
            self.fail(node, "ArgMax of a constant")
        if attrs.get("axis", 0) not in (1, -1):
            self.fail(node, f"ArgMax axis={attrs.get('axis', 0)} is not supported (only over the scores, axis 1)")
        last = int(attrs.get("select_last_index", 0))
        self.select_last_index = last
        self.action_of = ins[0]
        self.emit(node, f"for (int i = 1; i < {x.n}; i++)\n"
                        f"        if ({x.ref}[i] {'>=' if last else '>'} {x.ref}[action]) action = i;")
        self.action_name = node.output[0]

    def emit(self, node, code: str):
        outs = ", ".join(node.output)
        self.blocks.append(f"    /* {node.name or node.op_type}: {node.op_type} -> {outs} */\n    {code}")


_INT64 = 7  # onnx.TensorProto.INT64


def _attr(a):
    import onnx

    return onnx.helper.get_attribute_value(a)


def _float_array(lw: _Lowering, node, tensor) -> np.ndarray:
    import onnx
    from onnx import numpy_helper

    if tensor.data_type != onnx.TensorProto.FLOAT:
        lw.fail(node, f"constant {tensor.name!r} has ONNX type {tensor.data_type}; only float (1) is supported")
    a = numpy_helper.to_array(tensor).astype(np.float32)
    if not np.all(np.isfinite(a)):
        lw.fail(node, f"constant {tensor.name!r} holds NaN or inf")
    return a


def _require_onnx() -> None:
    """The compiler reads the graph with the ``onnx`` package, which comes with the ``[rl]`` extra (the
    compiled C needs nothing at run time); onnx alone is enough, torch is not."""
    import importlib.util

    if importlib.util.find_spec("onnx") is None:
        raise MissingExtraError("compiling a policy to C needs the onnx package of the [rl] extra, which is not "
                                "installed: pip install onnx (or 'wmpc-fmi[rl]')", "rl", ("onnx",))


def _meta_int(path: Path, meta: dict, key: str) -> int | None:
    if key not in meta:
        return None
    try:
        return int(meta[key])
    except ValueError:
        raise PolicyCompileError(f"{path}: metadata {key}={meta[key]!r} is not an integer") from None


def read_policy_graph(path: str | Path, catalog: Catalog | None = None) -> PolicyGraph:
    """Read and lower the policy ONNX ``path`` (as :func:`~wmpc_fmi.rl.onnx_export.export_onnx` writes it).

    Args:
        path: the ``.onnx`` file.
        catalog: if given, its size must equal the action count and its hash the file's
            ``wmpc.catalog_hash`` (which it supplies where the file has none).

    Returns:
        The lowered graph.

    Raises:
        PolicyCompileError: unreadable file, wrong signature (input ``observation`` ``(batch, n)`` float,
            outputs ``action``/``logits``), an unsupported op/shape/dtype (the message names the node),
            metadata that contradicts the graph, no catalog hash, or a catalog that does not fit.
        MissingExtraError: the ``onnx`` package (of the ``[rl]`` extra) is not installed.
    """
    _require_onnx()
    import onnx

    path = Path(path)
    try:
        data = path.read_bytes()
        model = onnx.load_from_string(data)
    except Exception as exc:  # noqa: BLE001 - protobuf raises DecodeError, onnx and the OS their own
        raise PolicyCompileError(f"{path}: not a readable ONNX file: {exc}") from exc
    g = model.graph
    meta = {p.key: p.value for p in model.metadata_props}
    lw = _Lowering(path, model)
    for t in g.initializer:
        lw.const[t.name] = _float_array(lw, None, t)
    inputs = [i for i in g.input if i.name not in lw.const]
    if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
        lw.fail(None, f"expected one input {INPUT_NAME!r}, got {[i.name for i in inputs]}")
    tt = inputs[0].type.tensor_type
    dims = [d.dim_value if d.HasField("dim_value") else None for d in tt.shape.dim]
    if tt.elem_type != onnx.TensorProto.FLOAT or len(dims) != 2 or not dims[1]:
        lw.fail(None, f"input {INPUT_NAME!r} must be float (batch, n), got type {tt.elem_type} shape {dims}")
    obs_dim = int(dims[1])
    if dims[0] not in (None, 1):
        lw.fail(None, f"input {INPUT_NAME!r} has a fixed batch of {dims[0]} (1 or symbolic expected)")
    outs = [o.name for o in g.output]
    if outs[:2] != list(OUTPUT_NAMES):
        lw.fail(None, f"expected outputs {list(OUTPUT_NAMES)}, got {outs}")
    lw.run[INPUT_NAME] = _Run(obs_dim, None)
    for node in g.node:
        for i in node.input:
            lw.remaining[i] = lw.remaining.get(i, 0) + 1
    for node in g.node:
        lw.lower(node)
    ops = [n.op_type for n in g.node]
    logits = lw.run.get(OUTPUT_NAMES[1])
    if logits is None or logits.slot is None:
        lw.fail(None, f"output {OUTPUT_NAMES[1]!r} is not computed from the observation")
    if lw.action_name != OUTPUT_NAMES[0] or lw.canon.get(lw.action_of, lw.action_of) != \
            lw.canon.get(OUTPUT_NAMES[1], OUTPUT_NAMES[1]):
        lw.fail(None, f"output {OUTPUT_NAMES[0]!r} must be the ArgMax of {OUTPUT_NAMES[1]!r}")
    n_actions = logits.n
    for key, value in (("wmpc.n_actions", n_actions), ("wmpc.obs_dim", obs_dim)):
        stored = _meta_int(path, meta, key)
        if stored is not None and stored != value:
            raise PolicyCompileError(f"{path}: metadata {key}={stored} but the graph has {value}")
    cat_hash = meta.get("wmpc.catalog_hash")
    if catalog is not None:
        if len(catalog) != n_actions:
            raise PolicyCompileError(f"{path}: {n_actions} actions but the catalog {catalog.source or ''} has "
                                     f"{len(catalog)} sets")
        if cat_hash and cat_hash != catalog.content_hash:
            raise PolicyCompileError(f"{path}: trained for catalog {cat_hash[:12]}…, given "
                                     f"{catalog.content_hash[:12]}… ({catalog.source})")
        cat_hash = catalog.content_hash
    if not cat_hash or len(cat_hash) != 64 or any(ch not in "0123456789abcdef" for ch in cat_hash):
        raise PolicyCompileError(f"{path}: metadata wmpc.catalog_hash={cat_hash!r} is not a SHA-256 hex digest "
                                 "(export the policy with its catalog, or pass the catalog)")
    return PolicyGraph(name=path.name, sha256=hashlib.sha256(data).hexdigest(), obs_dim=obs_dim,
                       n_actions=n_actions, metadata=meta, catalog_hash=cat_hash, tables=lw.tables,
                       blocks=lw.blocks, slot_size=lw.slot_size, n_slots=max(lw.n_slots, 1),
                       logits_ref=logits.ref, select_last_index=lw.select_last_index,
                       ops=ops)


# ------------------------------------------------------------------------------------------ C files


def _c_floats(a: np.ndarray, per_line: int = 8) -> str:
    # numpy's shortest float32 repr round-trips: the C table holds the graph's floats bit for bit
    vals = [np.format_float_scientific(v, unique=True, trim="-") + "f" for v in a.astype(np.float32).ravel()]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return "    " + ",\n    ".join(lines)


def template_values(graph: PolicyGraph) -> dict[str, object]:
    """Values of the ``@key@`` placeholders of the ``wmpc_policy_net`` templates."""
    names = json.loads(graph.metadata.get("wmpc.obs_names", "[]") or "[]")
    if len(names) != graph.obs_dim:
        names = [f"entry {i}" for i in range(graph.obs_dim)]
    tables = "\n".join(f"/* {name}: shape {list(a.shape)} */\nstatic const float {name}[{a.size}] = {{\n"
                       f"{_c_floats(a)}\n}};" for name, a in graph.tables.items())
    return {
        "onnx_name": graph.name.replace("*/", "*_/"),
        "onnx_sha256": graph.sha256,
        "learner": graph.learner,
        "obs_dim": graph.obs_dim,
        "n_actions": graph.n_actions,
        "catalog_hash": graph.catalog_hash,
        "catalog_hash32_hex": f"0x{graph.catalog_hash32:08x}",
        "obs_names_comment": "\n".join(f" *   [{i:2d}] {str(n).replace('*/', '*_/')}" for i, n in enumerate(names)),
        "select_last_index": graph.select_last_index,
        "work_bytes": 4 * graph.n_slots * graph.slot_size,
        "tables": tables,
        "n_slots": graph.n_slots,
        "slot_size": graph.slot_size,
        "body": "\n".join(graph.blocks),
        "logits_ref": graph.logits_ref,
    }


def generate_policy_c(policy: str | Path | PolicyGraph, out_dir: str | Path, *,
                      catalog: Catalog | None = None) -> list[Path]:
    """Write ``wmpc_policy_net.h`` and ``wmpc_policy_net.c`` for ``policy`` into ``out_dir``.

    Args:
        policy: the ``.onnx`` file or a graph from :func:`read_policy_graph`.
        out_dir: folder (created).
        catalog: checked against the file (see :func:`read_policy_graph`).

    Returns:
        The two written paths.

    Raises:
        PolicyCompileError: see :func:`read_policy_graph`.
        BuildError: a template is missing or out of step with this module.
    """
    from .controller import render_template

    graph = policy if isinstance(policy, PolicyGraph) else read_policy_graph(policy, catalog)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    values = template_values(graph)
    written = []
    for name in (NET_HEADER, NET_SOURCE):
        p = out / name
        p.write_text(render_template(name + ".in", values))
        written.append(p)
    log.info("compiled %s (%s, %d -> %d, ops %s) to %s", graph.name, graph.learner, graph.obs_dim,
             graph.n_actions, ",".join(dict.fromkeys(graph.ops)), out)
    return written


def build_policy_library(sources: list[str | Path] | str | Path, output: str | Path | None = None, *,
                         force: bool = False) -> Path:
    """Compile C sources (or the ``.c`` files of a folder) into a shared library for Python, with
    :data:`CFLAGS` (-Werror); reused while the sources and headers match its ``.sha256`` stamp.

    Raises:
        BuildError: no sources, or the compiler failed.
    """
    if isinstance(sources, (str, Path)) and Path(sources).is_dir():
        folder = Path(sources)
        srcs = sorted(p for p in folder.glob("wmpc_policy*.c"))
    else:
        srcs = [Path(s) for s in sources]
        folder = srcs[0].parent if srcs else Path(".")
    if not srcs or any(not p.is_file() for p in srcs):
        raise BuildError(f"{folder}: no policy C sources ({[str(p) for p in srcs]})")
    lib = Path(output) if output else folder / LIB_NAME
    stamp = lib.with_name(lib.name + ".sha256")
    digest = source_hash(*srcs, *sorted(folder.glob("*.h")), extra=" ".join(CFLAGS))
    if lib.exists() and not force and stamp.exists() and stamp.read_text() == digest:
        return lib
    compile_shared_library(srcs, lib, include_dirs=[folder], cflags=CFLAGS)
    stamp.write_text(digest)
    return lib


# ------------------------------------------------------------------------------------------ Python side

_FP = C.POINTER(C.c_float)
_IP = C.POINTER(C.c_int)
_SIGNATURES = {
    "wmpc_policy_step": (C.c_int, [_FP, _FP]),
    "wmpc_policy_run": (C.c_long, [C.c_long, _FP, _FP, _IP]),
    "wmpc_policy_obs_dim": (C.c_int, []),
    "wmpc_policy_n_actions": (C.c_int, []),
    "wmpc_policy_catalog_hash": (C.c_char_p, []),
    "wmpc_policy_catalog_hash32": (C.c_uint32, []),
    "wmpc_policy_onnx_sha256": (C.c_char_p, []),
}
REFUSED = -1
"""``WMPC_POLICY_REFUSED``: the step's answer to a non-finite observation."""


class PolicyNetLibrary:
    """The C symbols of ``wmpc_policy_net.h``, one to one (see that header)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._lib = bind_library(self, self.path, _SIGNATURES, "compiled policy")


class CompiledPolicy:
    """The compiled policy network behind the same ``reset``/``step``/``run``/``close`` as
    :class:`~wmpc_fmi.rl.onnx_policy.OnnxPolicy` (SI observations in).

    Args:
        library: a built library (:func:`build_policy_library`).
        catalog: if given, checked against the compiled-in size and hash.

    Raises:
        BuildError: the library does not load or lacks a symbol.
        PolicyError: the catalog does not fit.
    """

    raw_input = True

    def __init__(self, library: str | Path, catalog: Catalog | None = None):
        self.lib = PolicyNetLibrary(library)
        self.obs_dim = int(self.lib.wmpc_policy_obs_dim())
        self.n_actions = int(self.lib.wmpc_policy_n_actions())
        self.catalog_hash = self.lib.wmpc_policy_catalog_hash().decode()
        self.hash32 = int(self.lib.wmpc_policy_catalog_hash32())
        if catalog is not None:
            if len(catalog) != self.n_actions:
                raise PolicyError(f"CompiledPolicy({self.lib.path.name}): {self.n_actions} actions, the catalog "
                                  f"{catalog.source or ''} has {len(catalog)} sets")
            if catalog.content_hash != self.catalog_hash:
                raise PolicyError(f"CompiledPolicy({self.lib.path.name}): compiled for catalog "
                                  f"{self.catalog_hash[:12]}…, given {catalog.content_hash[:12]}…")

    def reset(self) -> None:
        """Nothing to reset (the policy has no memory)."""

    def run(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(actions (batch,) int64, logits (batch, n_actions) float32)`` for SI observations
        ``(batch, obs_dim)``; a non-finite row gets action :data:`REFUSED` (and logits 0)."""
        a = np.asarray(obs, dtype=np.float32)
        if a.ndim not in (1, 2) or a.shape[-1] != self.obs_dim:
            raise ObservationError(f"CompiledPolicy: expected shape ({self.obs_dim},) or (batch, {self.obs_dim}), "
                                   f"got {a.shape}")
        a = np.ascontiguousarray(np.atleast_2d(a))
        logits = np.zeros((a.shape[0], self.n_actions), np.float32)
        actions = np.zeros(a.shape[0], np.intc)
        self.lib.wmpc_policy_run(a.shape[0], a.ctypes.data_as(_FP), logits.ctypes.data_as(_FP),
                                 actions.ctypes.data_as(_IP))
        return actions.astype(np.int64), logits

    def step(self, obs) -> int:
        """Catalog index for one SI observation ``(obs_dim,)``.

        Raises:
            ObservationError: wrong shape or non-finite values (the C step refuses them).
        """
        a = check_observation(obs, self.obs_dim, where="CompiledPolicy.step")
        if a.ndim != 1:
            raise PolicyError(f"CompiledPolicy.step takes one observation ({self.obs_dim},), got {a.shape}")
        x = np.ascontiguousarray(a)
        act = int(self.lib.wmpc_policy_step(x.ctypes.data_as(_FP), None))
        if act == REFUSED:  # cannot happen after check_observation; kept as the C contract's guard
            raise ObservationError("CompiledPolicy.step: the C step refused the observation")
        return act

    def close(self) -> None:
        pass
