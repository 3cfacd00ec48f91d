"""A status query from a client that is not tgpo's: Python grpcio stubs generated from the
.proto files, as a user would write them (README: "Status from Python").

Usage: python3 tests/python/status.py HOST:PORT
Prints one JSON line: the learner's status and the health of its services.
Imported (deploy/cluster_test.py): `Learner(addr).query()` returns the same dictionary.

Credentials, as tgpo's own clients take them: the token from TGPO_TOKEN (or the file named by
TGPO_TOKEN_FILE), sent as `authorization: Bearer <token>`; TLS when TGPO_TLS_CA names the CA
certificate (TGPO_TLS_CERT and TGPO_TLS_KEY add a client certificate for mutual TLS,
TGPO_TLS_DOMAIN the name the server's certificate carries).
"""
import json
import os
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


def _read(path):
    return pathlib.Path(path).read_bytes() if path else None


def channel(addr, ca=None, cert=None, key=None, domain=None):
    """A plaintext channel, or TLS when a CA is given (arguments or TGPO_TLS_* variables)."""
    ca = ca or os.environ.get("TGPO_TLS_CA")
    cert = cert or os.environ.get("TGPO_TLS_CERT")
    key = key or os.environ.get("TGPO_TLS_KEY")
    domain = domain or os.environ.get("TGPO_TLS_DOMAIN")
    if not ca:
        return grpc.insecure_channel(addr)
    creds = grpc.ssl_channel_credentials(
        root_certificates=_read(ca), private_key=_read(key), certificate_chain=_read(cert)
    )
    options = [("grpc.ssl_target_name_override", domain)] if domain else []
    return grpc.secure_channel(addr, creds, options=options)


def token_metadata(token=None):
    """`authorization: Bearer <token>` (TGPO_TOKEN or TGPO_TOKEN_FILE), or nothing."""
    token = token or os.environ.get("TGPO_TOKEN")
    if not token and os.environ.get("TGPO_TOKEN_FILE"):
        token = pathlib.Path(os.environ["TGPO_TOKEN_FILE"]).read_text().strip()
    return [("authorization", f"Bearer {token}")] if token else []


class Learner:
    """A learner's Status and grpc.health.v1 over one channel."""

    def __init__(self, addr, token=None, **tls):
        from grpc_health.v1 import health_pb2, health_pb2_grpc  # grpcio-health-checking

        self.pb, grpc_mod = _stubs()
        self.health_pb2 = health_pb2
        ch = channel(addr, **tls)
        self.metadata = token_metadata(token)
        self.learner = grpc_mod.LearnerStub(ch)
        self.health = health_pb2_grpc.HealthStub(ch)

    def query(self, timeout=10):
        status = self.learner.Status(self.pb.LearnerStatusRequest(), timeout=timeout, metadata=self.metadata)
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
