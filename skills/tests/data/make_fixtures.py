"""Writes the tiny ONNX models that the skills crate's tests run through ONNX Runtime.

Every weight is a small multiple of 1/16 or 1/32, exact in float32, given by a closed form that
the Rust tests (tests/common/mod.rs, `weight` and `bias`) compute too: they evaluate the same
network by hand and compare it with ONNX Runtime's output.

Usage: make-fixtures (installs `onnx`, then runs this with the output folder as argument).
"""

import sys
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
IR_VERSION = 8


def weight(layer: int, rows: int, cols: int) -> np.ndarray:
    """W[i, j] for Y = X W + b, i over inputs, j over outputs."""
    w = np.empty((rows, cols), dtype=np.float32)
    for i in range(rows):
        for j in range(cols):
            w[i, j] = (((i * 7 + j * 3 + layer * 5) % 11) - 5) / 16.0
    return w


def bias(layer: int, cols: int) -> np.ndarray:
    return np.array([(((j * 5 + layer * 3) % 7) - 3) / 32.0 for j in range(cols)], dtype=np.float32)


def dense(nodes, inits, layer, x, rows, cols, activation):
    w, b = f"W{layer}", f"b{layer}"
    inits += [numpy_helper.from_array(weight(layer, rows, cols), w),
              numpy_helper.from_array(bias(layer, cols), b)]
    y = f"dense{layer}"
    nodes.append(helper.make_node("Gemm", [x, w, b], [y]))
    if activation is None:
        return y
    z = f"{activation.lower()}{layer}"
    nodes.append(helper.make_node(activation, [y], [z]))
    return z


def tensor(name, width):
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, ["batch", width])


def save(graph, path: Path):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="orl skills make_fixtures.py")
    model.ir_version = IR_VERSION
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    print(f"wrote {path} ({path.stat().st_size} bytes)")


def policy(out: Path):
    """Goal-conditioned policy: [observation(5), goal(2)] -> 16 ReLU -> 3 tanh = action in [-1, 1]."""
    nodes, inits = [], []
    nodes.append(helper.make_node("Concat", ["observation", "goal"], ["joint"], axis=1))
    h = dense(nodes, inits, 0, "joint", 7, 16, "Relu")
    a = dense(nodes, inits, 1, h, 16, 3, "Tanh")
    nodes.append(helper.make_node("Identity", [a], ["action"]))
    graph = helper.make_graph(nodes, "policy", [tensor("observation", 5), tensor("goal", 2)],
                              [tensor("action", 3)], inits)
    save(graph, out / "policy_mlp.onnx")


def discriminator(out: Path):
    """State discriminator as released: 5 -> 32 ReLU -> 64 ReLU -> 1 sigmoid."""
    nodes, inits = [], []
    h = dense(nodes, inits, 2, "state", 5, 32, "Relu")
    h = dense(nodes, inits, 3, h, 32, 64, "Relu")
    p = dense(nodes, inits, 4, h, 64, 1, "Sigmoid")
    nodes.append(helper.make_node("Identity", [p], ["success_probability"]))
    graph = helper.make_graph(nodes, "discriminator", [tensor("state", 5)],
                              [tensor("success_probability", 1)], inits)
    save(graph, out / "discriminator_mlp.onnx")


def sb3_style_policy(out: Path):
    """Shaped like Stable-Baselines3's ONNX export of PPO: input "input", outputs "actions"
    (unsquashed, clipped by the caller) and "values"; no goal input."""
    nodes, inits = [], []
    a = dense(nodes, inits, 5, "input", 5, 3, None)
    v = dense(nodes, inits, 6, "input", 5, 1, None)
    nodes.append(helper.make_node("Identity", [a], ["actions"]))
    nodes.append(helper.make_node("Identity", [v], ["values"]))
    graph = helper.make_graph(nodes, "sb3_style_policy", [tensor("input", 5)],
                              [tensor("actions", 3), tensor("values", 1)], inits)
    save(graph, out / "sb3_style_policy.onnx")


if __name__ == "__main__":
    out = Path(sys.argv[1])
    policy(out)
    discriminator(out)
    sb3_style_policy(out)
