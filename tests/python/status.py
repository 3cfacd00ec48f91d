"""A status query from a client that is not tgpo's: Python grpcio stubs generated from the
.proto files, as a user would write them (README: "Status from Python").

Usage: python3 tests/python/status.py HOST:PORT
Prints one JSON line: the learner's status and the health of its services.
"""
import json
import pathlib
import sys
import tempfile

from google.protobuf import json_format
from grpc_tools import protoc
import grpc

root = pathlib.Path(__file__).resolve().parents[2] / "proto" / "proto"
out = pathlib.Path(tempfile.mkdtemp())
protos = [str(p.relative_to(root)) for p in (root / "tgpo" / "v1").glob("*.proto")]
include = pathlib.Path(protoc.__file__).parent / "_proto"
rc = protoc.main(["protoc", f"-I{root}", f"-I{include}", f"--python_out={out}", f"--grpc_python_out={out}", *protos])
if rc != 0:
    sys.exit(f"protoc failed ({rc})")
sys.path.insert(0, str(out))
from tgpo.v1 import learner_pb2, learner_pb2_grpc  # noqa: E402

from grpc_health.v1 import health_pb2, health_pb2_grpc  # noqa: E402  (grpcio-health-checking)

channel = grpc.insecure_channel(sys.argv[1])
status = learner_pb2_grpc.LearnerStub(channel).Status(learner_pb2.LearnerStatusRequest(), timeout=10)
health = health_pb2_grpc.HealthStub(channel)
serving = {
    name: health_pb2.HealthCheckResponse.ServingStatus.Name(
        health.Check(health_pb2.HealthCheckRequest(service=name), timeout=10).status
    )
    for name in ["tgpo.v1.Learner", "tgpo.v1.Replay"]
}
print(json.dumps({"status": json_format.MessageToDict(status), "health": serving}))
