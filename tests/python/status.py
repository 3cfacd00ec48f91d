"""A status query from a client that is not tgpo's: Python grpcio stubs generated from the
.proto files, as a user would write them (README: "Status from Python").

Usage: python3 tests/python/status.py HOST:PORT
Prints one JSON line: the learner's status and the health of its services.
Imported (deploy/cluster_test.py): `Learner(addr).query()` returns the same dictionary.
"""
import json
import pathlib
import sys
import tempfile

from google.protobuf import json_format
from grpc_tools import protoc
import grpc


def _stubs():
    root = pathlib.Path(__file__).resolve().parents[2] / "proto" / "proto"
    out = pathlib.Path(tempfile.mkdtemp())
    protos = [str(p.relative_to(root)) for p in (root / "tgpo" / "v1").glob("*.proto")]
    include = pathlib.Path(protoc.__file__).parent / "_proto"
    args = ["protoc", f"-I{root}", f"-I{include}", f"--python_out={out}", f"--grpc_python_out={out}", *protos]
    rc = protoc.main(args)
    if rc != 0:
        sys.exit(f"protoc failed ({rc})")
    sys.path.insert(0, str(out))
    from tgpo.v1 import learner_pb2, learner_pb2_grpc

    return learner_pb2, learner_pb2_grpc


class Learner:
    """A learner's Status and grpc.health.v1 over one channel."""

    def __init__(self, addr):
        from grpc_health.v1 import health_pb2, health_pb2_grpc  # grpcio-health-checking

        self.pb, grpc_mod = _stubs()
        self.health_pb2 = health_pb2
        channel = grpc.insecure_channel(addr)
        self.learner = grpc_mod.LearnerStub(channel)
        self.health = health_pb2_grpc.HealthStub(channel)

    def query(self, timeout=10):
        status = self.learner.Status(self.pb.LearnerStatusRequest(), timeout=timeout)
        serving = {name: self.serving(name, timeout) for name in ["tgpo.v1.Learner", "tgpo.v1.Replay"]}
        return {
            "status": json_format.MessageToDict(status, preserving_proto_field_name=False),
            "health": serving,
        }


    def serving(self, name, timeout=10):
        """SERVING, NOT_SERVING, … or the error code (NOT_FOUND: a service this server lacks)."""
        try:
            r = self.health.Check(self.health_pb2.HealthCheckRequest(service=name), timeout=timeout)
            return self.health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)
        except grpc.RpcError as e:
            return e.code().name


if __name__ == "__main__":
    print(json.dumps(Learner(sys.argv[1]).query()))
