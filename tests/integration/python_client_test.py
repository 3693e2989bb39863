#!/usr/bin/python3
"""End-to-end test of mugshotd from Python with Debian's grpcio.

Generates Python stubs for mugshot.proto and health.proto into a temp dir
with grpc_tools.protoc, starts the real mugshotd on a free port, and calls
every RPC plus grpc.health.v1.Health/Check; then a second mugshotd with TLS
(certificates made by the openssl CLI) and bearer tokens, called through a
secure channel with per-call metadata. The encoded payloads come from
the C++ helper mugshot_server_fixtures (Debian's Python has no zstd module,
and the test should not copy the codec's layout).

Usage: python_client_test.py --mugshotd PATH --fixtures PATH
           --proto-dir DIR --health-proto FILE
"""
import argparse
import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import unittest

ARGS = None
PREFIX = "mugshotd listening on "


def generate_stubs(out_dir):
    from grpc_tools import protoc  # Debian python3-grpc-tools
    health_dir = os.path.dirname(ARGS.health_proto)
    for proto_dir, proto in ((ARGS.proto_dir, os.path.join(ARGS.proto_dir, "mugshot.proto")),
                             (health_dir, ARGS.health_proto)):
        rc = protoc.main(["grpc_tools.protoc", "-I" + proto_dir,
                          "-I/usr/include",  # google/protobuf/timestamp.proto
                          "--python_out=" + out_dir,
                          "--grpc_python_out=" + out_dir, proto])
        if rc != 0:
            raise RuntimeError("protoc failed for %s" % proto)
    sys.path.insert(0, out_dir)


class Server:
    def __init__(self, db_path, extra=()):
        self.proc = subprocess.Popen(
            [ARGS.mugshotd, "--listen", "127.0.0.1:0", "--db", db_path,
             "--workers", "2"] + list(extra),
            stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith(PREFIX):
            self.proc.kill()
            raise RuntimeError("no port line from mugshotd, got %r" % line)
        self.address = line[len(PREFIX):].strip()

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=60)


class ServerCase:
    """What both test classes share: stubs generated into a temp dir, the
    C++ fixtures, one mugshotd (started by the subclass through start())
    and a channel to it, stopped and checked at the end."""

    @classmethod
    def prepare(cls, prefix):
        import grpc
        cls.grpc = grpc
        cls.tmp = tempfile.mkdtemp(prefix=prefix)
        stubs = os.path.join(cls.tmp, "stubs")
        os.mkdir(stubs)
        generate_stubs(stubs)
        cls.pb = importlib.import_module("mugshot_pb2")
        cls.pb_grpc = importlib.import_module("mugshot_pb2_grpc")
        cls.hpb = importlib.import_module("health_pb2")
        cls.hpb_grpc = importlib.import_module("health_pb2_grpc")
        fixtures = os.path.join(cls.tmp, "fixtures")
        os.mkdir(fixtures)
        subprocess.run([ARGS.fixtures, fixtures], check=True)
        with open(os.path.join(fixtures, "fixtures.json")) as f:
            cls.meta = json.load(f)
        cls.blobs = {}
        for name in ("box_a", "box_b"):
            with open(os.path.join(fixtures, name + ".cluster"), "rb") as f:
                cls.blobs[name] = f.read()
        with open(os.path.join(fixtures, "scene.depth"), "rb") as f:
            cls.scene_depth = f.read()

    @classmethod
    def start(cls, extra, credentials=None):
        cls.server = Server(os.path.join(cls.tmp, "t.db"), extra)
        cls.channel = (cls.grpc.secure_channel(cls.server.address, credentials)
                       if credentials else
                       cls.grpc.insecure_channel(cls.server.address))
        cls.stub = cls.pb_grpc.MugshotStub(cls.channel)
        cls.health = cls.hpb_grpc.HealthStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        code = cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)
        if code != 0:
            raise AssertionError("mugshotd exited with %d" % code)

    def cluster(self, name, with_plane=True):
        pb = self.pb
        m = self.meta[name]
        c = pb.Cloud(cluster=pb.PackedCluster(
            point_count=m["point_count"], quantum_m=m["quantum_m"],
            data=self.blobs[name]))
        if with_plane:
            c.cluster.plane.extend(self.meta["plane"])
        return c


class PythonClientTest(ServerCase, unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.prepare("mugshot-pytest-")
        cls.start([])

    # -- helpers
    def scene(self):
        pb = self.pb
        s = self.meta["scene"]
        return pb.Cloud(frame=pb.RgbdFrame(
            width=s["width"], height=s["height"], fx=s["fx"], fy=s["fy"],
            cx=s["cx"], cy=s["cy"], depth_unit_m=s["depth_unit_m"],
            depth_encoding=pb.DEPTH_ENCODING_ZSTD, depth=self.scene_depth,
            color_encoding=pb.COLOR_ENCODING_NONE))

    def add(self, obj, cloud, **metadata):
        return self.stub.AddView(
            self.pb.AddViewRequest(object=obj, cloud=cloud, metadata=metadata),
            timeout=60)

    def names(self):
        resp = self.stub.ListObjects(self.pb.ListObjectsRequest(), timeout=60)
        return {o.name: o.view_count for o in resp.objects}

    def setUp(self):
        # Each test starts from an empty database and stores what it needs,
        # so the tests pass in any order and alone.
        for name in self.names():
            self.stub.DeleteObject(self.pb.DeleteObjectRequest(name=name),
                                   timeout=60)
        self.assertEqual(self.names(), {})

    # -- tests
    def test_1_health_and_info(self):
        resp = self.health.Check(self.hpb.HealthCheckRequest(), timeout=30)
        self.assertEqual(resp.status, self.hpb.HealthCheckResponse.SERVING)
        info = self.stub.GetInfo(self.pb.GetInfoRequest(), timeout=30)
        self.assertRegex(info.version, r"^\d+\.\d+\.\d+$")
        self.assertEqual(sorted(info.metrics),
                         sorted(["l1", "l2", "bhattacharyya", "kl", "chi2", "hik"]))
        self.assertEqual(list(info.stages),
                         ["vfh", "vfh+geometry", "vfh+geometry+color"])
        self.assertTrue(json.loads(info.descriptor_settings))
        self.assertEqual(info.max_message_bytes, 64 << 20)
        self.assertTrue(info.database_path.endswith("t.db"))
        self.assertGreater(info.database_bytes, 0)

    def test_2_add_view_and_list(self):
        r = self.add("box_a", self.cluster("box_a"), source="python")
        self.assertTrue(r.created)
        self.assertGreater(r.view_id, 0)
        self.assertTrue(r.geometry.plane_known)
        # The box is 0.15 m tall on the plane (1 mm quantum, 3 mm sampling).
        self.assertAlmostEqual(r.geometry.height_m, 0.15, delta=0.01)
        again = self.add("box_a", self.cluster("box_a"))
        self.assertFalse(again.created)
        self.assertEqual(again.view_id, r.view_id)
        self.assertEqual(self.names(), {"box_a": 1})

    def test_3_add_views_stream(self):
        pb = self.pb
        self.assertTrue(self.add("box_a", self.cluster("box_a")).created)
        reqs = [pb.AddViewRequest(object="box_b", cloud=self.cluster("box_b")),
                pb.AddViewRequest(object="", cloud=self.cluster("box_b")),
                pb.AddViewRequest(object="box_a", cloud=self.cluster("box_a"))]
        s = self.stub.AddViews(iter(reqs), timeout=60)
        self.assertEqual((s.received, s.created, s.duplicates, s.failed),
                         (3, 1, 1, 1))
        self.assertEqual(len(s.view_ids), 3)
        self.assertGreater(s.view_ids[0], 0)
        self.assertEqual(s.view_ids[1], 0)
        self.assertEqual(len(s.errors), 1)
        self.assertTrue(s.errors[0].startswith("view 1: INVALID_ARGUMENT"),
                        s.errors[0])
        self.assertEqual(self.names(), {"box_a": 1, "box_b": 1})

    def test_4_classify_cluster_and_scene(self):
        pb = self.pb
        for name in ("box_a", "box_b"):
            self.assertTrue(self.add(name, self.cluster(name)).created)
        for name in ("box_a", "box_b"):
            r = self.stub.Classify(pb.ClassifyRequest(
                cloud=self.cluster(name),
                options=pb.ClassifyOptions(disable_unknown=True,
                                           metric=pb.METRIC_L1, k=5)),
                timeout=60)
            self.assertEqual(len(r.objects), 1)
            self.assertEqual(r.objects[0].label, name)
            self.assertGreater(len(r.objects[0].candidates), 0)
            self.assertGreaterEqual(r.timings.total_ms, r.timings.decode_ms)
        r = self.stub.Classify(pb.ClassifyRequest(
            cloud=self.scene(), options=pb.ClassifyOptions(include_indices=True)),
            timeout=60)
        self.assertEqual(len(r.plane), 4)
        self.assertGreaterEqual(len(r.objects), 1)
        o = r.objects[0]
        self.assertEqual(len(o.indices), o.point_count)
        n = self.meta["scene"]["width"] * self.meta["scene"]["height"]
        self.assertTrue(all(i < n for i in o.indices))

    def test_5_errors_have_codes(self):
        pb, grpc = self.pb, self.grpc
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.Classify(pb.ClassifyRequest(), timeout=30)
        self.assertEqual(e.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("cloud is missing", e.exception.details())
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.DeleteObject(pb.DeleteObjectRequest(name="nope"), timeout=30)
        self.assertEqual(e.exception.code(), grpc.StatusCode.NOT_FOUND)
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.DeleteView(pb.DeleteViewRequest(view_id=424242), timeout=30)
        self.assertEqual(e.exception.code(), grpc.StatusCode.NOT_FOUND)

    def test_6_delete_view_and_object(self):
        pb = self.pb
        for name in ("box_a", "box_b"):
            self.assertTrue(self.add(name, self.cluster(name)).created)
        r = self.add("box_c", self.cluster("box_a"))
        self.assertTrue(r.created)
        self.add("box_c", self.cluster("box_b"))
        self.assertEqual(self.names()["box_c"], 2)
        self.stub.DeleteView(pb.DeleteViewRequest(view_id=r.view_id), timeout=30)
        self.assertEqual(self.names()["box_c"], 1)
        d = self.stub.DeleteObject(pb.DeleteObjectRequest(name="box_c"), timeout=30)
        self.assertEqual(d.views_deleted, 1)
        self.assertNotIn("box_c", self.names())
        info = self.stub.GetInfo(pb.GetInfoRequest(), timeout=30)
        self.assertEqual((info.object_count, info.view_count), (2, 2))


OPENSSL = "/usr/bin/openssl"
READ_TOKEN = "py-read-token-0123456789abcdef"
WRITE_TOKEN = "py-write-token-fedcba9876543210"


def make_pki(d):
    """A CA and a server certificate for IP:127.0.0.1 (EC P-256), as a
    robot's deployment would have them; returns (ca.pem, server.pem,
    server.key)."""
    def run(*argv):
        subprocess.run([OPENSSL] + list(argv), check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    p = lambda name: os.path.join(d, name)
    with open(p("server.ext"), "w") as f:
        f.write("subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                "basicConstraints=CA:FALSE\n"
                "keyUsage=digitalSignature,keyEncipherment\n"
                "extendedKeyUsage=serverAuth\n")
    run("req", "-x509", "-newkey", "ec", "-pkeyopt",
        "ec_paramgen_curve:prime256v1", "-nodes", "-keyout", p("ca.key"),
        "-out", p("ca.pem"), "-days", "2", "-subj", "/CN=mugshot py test ca",
        "-addext", "basicConstraints=critical,CA:TRUE",
        "-addext", "keyUsage=critical,keyCertSign,cRLSign")
    run("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
        "-nodes", "-keyout", p("server.key"), "-out", p("server.csr"),
        "-subj", "/CN=localhost")
    run("x509", "-req", "-in", p("server.csr"), "-CA", p("ca.pem"),
        "-CAkey", p("ca.key"), "-set_serial", "2", "-days", "2",
        "-extfile", p("server.ext"), "-out", p("server.pem"))
    return p("ca.pem"), p("server.pem"), p("server.key")


@unittest.skipUnless(os.access(OPENSSL, os.X_OK),
                     OPENSSL + " is needed (apt install openssl)")
class PythonTlsTokenTest(ServerCase, unittest.TestCase):
    """A Python robot talking to mugshotd over TLS with bearer tokens, as
    docs/DEPLOY.md sets it up: the CA verifies the server, the token's role
    decides what a call may do."""

    @classmethod
    def setUpClass(cls):
        cls.prepare("mugshot-pytls-")
        ca, cert, key = make_pki(cls.tmp)
        tokens = os.path.join(cls.tmp, "tokens")
        with open(tokens, "w") as f:
            f.write("read %s\nwrite %s\n" % (READ_TOKEN, WRITE_TOKEN))
        with open(ca, "rb") as f:
            creds = cls.grpc.ssl_channel_credentials(root_certificates=f.read())
        cls.start(["--tls-cert", cert, "--tls-key", key,
                   "--auth-token-file", tokens], creds)

    @staticmethod
    def bearer(token):
        return (("authorization", "Bearer " + token),)

    def test_1_health_is_open_and_calls_need_a_token(self):
        resp = self.health.Check(self.hpb.HealthCheckRequest(), timeout=30)
        self.assertEqual(resp.status, self.hpb.HealthCheckResponse.SERVING)
        with self.assertRaises(self.grpc.RpcError) as e:
            self.stub.ListObjects(self.pb.ListObjectsRequest(), timeout=30)
        self.assertEqual(e.exception.code(),
                         self.grpc.StatusCode.UNAUTHENTICATED)
        with self.assertRaises(self.grpc.RpcError) as e:
            self.stub.ListObjects(self.pb.ListObjectsRequest(), timeout=30,
                                  metadata=self.bearer("not-a-token-" * 2))
        self.assertEqual(e.exception.code(),
                         self.grpc.StatusCode.UNAUTHENTICATED)

    def test_2_roles(self):
        req = self.pb.AddViewRequest(object="box_a", cloud=self.cluster("box_a"))
        with self.assertRaises(self.grpc.RpcError) as e:
            self.stub.AddView(req, timeout=60,
                              metadata=self.bearer(READ_TOKEN))
        self.assertEqual(e.exception.code(),
                         self.grpc.StatusCode.PERMISSION_DENIED)
        listed = self.stub.ListObjects(self.pb.ListObjectsRequest(),
                                       timeout=30,
                                       metadata=self.bearer(READ_TOKEN))
        self.assertEqual(len(listed.objects), 0)  # the refused view is not in

        r = self.stub.AddView(req, timeout=60,
                              metadata=self.bearer(WRITE_TOKEN))
        self.assertTrue(r.created)
        c = self.stub.Classify(self.pb.ClassifyRequest(
            cloud=self.cluster("box_a"),
            options=self.pb.ClassifyOptions(disable_unknown=True)),
            timeout=60, metadata=self.bearer(READ_TOKEN))
        self.assertEqual([o.label for o in c.objects], ["box_a"])

    def test_3_plaintext_client_is_refused(self):
        plain = self.grpc.insecure_channel(self.server.address)
        try:
            stub = self.pb_grpc.MugshotStub(plain)
            with self.assertRaises(self.grpc.RpcError) as e:
                stub.ListObjects(self.pb.ListObjectsRequest(), timeout=10,
                                 metadata=self.bearer(READ_TOKEN))
            self.assertEqual(e.exception.code(),
                             self.grpc.StatusCode.UNAVAILABLE)
        finally:
            plain.close()


def main():
    global ARGS
    parser = argparse.ArgumentParser()
    parser.add_argument("--mugshotd", required=True)
    parser.add_argument("--fixtures", required=True)
    parser.add_argument("--proto-dir", required=True)
    parser.add_argument("--health-proto", required=True)
    parser.add_argument("--reverse", action="store_true",
                        help="run each class's tests in reverse name order "
                             "(CTest runs both orders: none may depend on "
                             "another)")
    ARGS, rest = parser.parse_known_args()
    loader = unittest.TestLoader()
    if ARGS.reverse:
        loader.sortTestMethodsUsing = lambda a, b: (a < b) - (a > b)
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2, testLoader=loader)


if __name__ == "__main__":
    main()
