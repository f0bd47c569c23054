"""Write hang.onnx, a model that never returns: an ONNX Loop of 10^15 iterations before
its constant action (throttle 0.3). tract does not run Loop; ONNX Runtime spins in it
until roadtest's step limit stops the call (tests/evaluate.rs).

    pip install onnx && python policies/examples/export_hang.py policies/examples/
"""

import sys

import onnx
from onnx import TensorProto as T
from onnx import helper

body = helper.make_graph(
    [
        helper.make_node("Identity", ["cond_in"], ["cond_out"]),
        helper.make_node("Add", ["acc_in", "one"], ["acc_out"]),
    ],
    "body",
    [
        helper.make_tensor_value_info("i", T.INT64, []),
        helper.make_tensor_value_info("cond_in", T.BOOL, []),
        helper.make_tensor_value_info("acc_in", T.FLOAT, [1]),
    ],
    [
        helper.make_tensor_value_info("cond_out", T.BOOL, []),
        helper.make_tensor_value_info("acc_out", T.FLOAT, [1]),
    ],
    [helper.make_tensor("one", T.FLOAT, [1], [1.0])],
)
nodes = [
    helper.make_node("Loop", ["trips", "cond", "acc0"], ["acc"], body=body),
    # action [B, 3] = base + 0 x (telemetry[:, :1, :1] and the loop's count)
    helper.make_node("Slice", ["telemetry", "s0", "s1", "ax"], ["t1"]),
    helper.make_node("Reshape", ["t1", "shp"], ["t2"]),
    helper.make_node("Mul", ["t2", "zero"], ["t3"]),
    helper.make_node("Mul", ["acc", "zero"], ["acc0x"]),
    helper.make_node("Add", ["t3", "acc0x"], ["t4"]),
    helper.make_node("Add", ["t4", "base"], ["action"]),
]
graph = helper.make_graph(
    nodes,
    "hang",
    [helper.make_tensor_value_info("telemetry", T.FLOAT, ["B", 5, 5])],
    [helper.make_tensor_value_info("action", T.FLOAT, ["B", 3])],
    [
        helper.make_tensor("trips", T.INT64, [], [10**15]),
        helper.make_tensor("cond", T.BOOL, [], [True]),
        helper.make_tensor("acc0", T.FLOAT, [1], [0.0]),
        helper.make_tensor("s0", T.INT64, [3], [0, 0, 0]),
        helper.make_tensor("s1", T.INT64, [3], [2**62, 1, 1]),
        helper.make_tensor("ax", T.INT64, [3], [0, 1, 2]),
        helper.make_tensor("shp", T.INT64, [2], [-1, 1]),
        helper.make_tensor("zero", T.FLOAT, [1], [0.0]),
        helper.make_tensor("base", T.FLOAT, [3], [0.3, 0.0, 0.0]),
    ],
)
model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
model.ir_version = 8
onnx.checker.check_model(model)
onnx.save(model, f"{sys.argv[1] if len(sys.argv) > 1 else '.'}/hang.onnx")
