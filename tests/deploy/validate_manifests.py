#!/usr/bin/env python3
"""Offline check of deploy/k8s, deploy/compose.yaml and deploy/Containerfile.

No Kubernetes schema validator (kubeconform, kubeval) is packaged for Debian
12, so this parses every manifest with PyYAML and checks the fields the
deployment relies on: kinds and names, selectors matching pod labels,
Services selecting pods on the gRPC port, the writer's PersistentVolume and
the replicas' emptyDir at /data, args (the replicas follow the writer with
--replica-of), native gRPC probes on the container port, resource requests
and limits, and a non-root, read-only-root security context that agrees
with the image's numeric USER.

  validate_manifests.py [--repo DIR] [--mugshotd BIN] [--self-test]

--mugshotd also checks that every flag the manifests pass exists in
`mugshotd --help`. --self-test breaks known fields in memory and fails
unless each break is reported (so the checks themselves can fail).
Exit 0 when clean, 1 with one line per problem.
"""

import argparse
import copy
import os
import re
import subprocess
import sys

import yaml

PORT = 50051
UID = 10001
IMAGE = "localhost/mugshot"
KNOWN_KINDS = {"Service", "StatefulSet", "Deployment"}


def load_all(path):
    with open(path, encoding="utf-8") as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def quantity(q):
    """Kubernetes quantity -> float (cores or bytes)."""
    s = str(q)
    units = {"m": 1e-3, "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40,
             "k": 1e3, "M": 1e6, "G": 1e9, "T": 1e12}
    m = re.fullmatch(r"([0-9.]+)([A-Za-z]*)", s)
    if not m or (m.group(2) and m.group(2) not in units):
        raise ValueError(f"bad quantity {s!r}")
    return float(m.group(1)) * units.get(m.group(2), 1)


def selects(selector, labels):
    return bool(selector) and all(labels.get(k) == v
                                  for k, v in selector.items())


class Checker:
    def __init__(self):
        self.errors = []

    def err(self, where, msg):
        self.errors.append(f"{where}: {msg}")

    def expect(self, cond, where, msg):
        if not cond:
            self.err(where, msg)
        return cond

    # --- kubernetes -------------------------------------------------------

    def k8s(self, docs, kustomization, files):
        by_kind = {}
        for fname, d in docs:
            where = f"{fname}:{d.get('kind')}/{(d.get('metadata') or {}).get('name')}"
            self.expect(d.get("kind") in KNOWN_KINDS, where, "unexpected kind")
            self.expect("apiVersion" in d, where, "no apiVersion")
            meta = d.get("metadata") or {}
            self.expect(meta.get("name"), where, "no metadata.name")
            self.expect("namespace" not in meta, where,
                        "sets a namespace (manifests must be namespace-less)")
            by_kind.setdefault(d.get("kind"), []).append((where, d))

        listed = kustomization.get("resources") or []
        self.expect(sorted(listed) == sorted(files), "kustomization.yaml",
                    f"resources {listed} != manifest files {files}")
        self.expect(any(i.get("name") == IMAGE
                        for i in kustomization.get("images") or []),
                    "kustomization.yaml", f"no images entry for {IMAGE}")

        services = {d["metadata"]["name"]: (w, d)
                    for w, d in by_kind.get("Service", [])}
        sts = by_kind.get("StatefulSet", [])
        deps = by_kind.get("Deployment", [])
        self.expect(len(sts) == 1, "k8s", f"want 1 StatefulSet, got {len(sts)}")
        self.expect(len(deps) == 1, "k8s", f"want 1 Deployment, got {len(deps)}")

        for where, svc in services.values():
            spec = svc.get("spec") or {}
            ports = spec.get("ports") or []
            self.expect(any(p.get("port") == PORT for p in ports), where,
                        f"no port {PORT}")
            pods = [d for _, d in sts + deps
                    if selects(spec.get("selector"),
                               d["spec"]["template"]["metadata"].get("labels") or {})]
            self.expect(len(pods) == 1, where,
                        f"selector matches {len(pods)} workloads, want 1")
            for p in ports:
                tp = p.get("targetPort", p.get("port"))
                for w in pods:
                    cports = [cp for c in w["spec"]["template"]["spec"]["containers"]
                              for cp in c.get("ports") or []]
                    self.expect(any(cp.get("name") == tp or cp.get("containerPort") == tp
                                    for cp in cports), where,
                                f"targetPort {tp!r} is no container port")

        writer_addr = None
        for where, s in sts:
            spec = s["spec"]
            self.expect(spec.get("replicas") == 1, where, "writer must have 1 replica")
            svc_name = spec.get("serviceName")
            svc = services.get(svc_name)
            if self.expect(svc is not None, where, f"serviceName {svc_name!r} has no Service"):
                self.expect(svc[1]["spec"].get("clusterIP") == "None", where,
                            f"Service {svc_name} must be headless")
            vcts = {v["metadata"]["name"]: v for v in spec.get("volumeClaimTemplates") or []}
            for name, v in vcts.items():
                self.expect(((v.get("spec") or {}).get("resources") or {})
                            .get("requests", {}).get("storage"), where,
                            f"volumeClaimTemplate {name} requests no storage")
            c = self.workload(where, s, extra_volumes=set(vcts))
            data = self.mount_at(c, "/data")
            self.expect(data in vcts, where, "/data is not on a volumeClaimTemplate")
            self.expect(self.arg(c, "--db") == "/data/mugshot.db", where,
                        "--db is not /data/mugshot.db")
            self.expect("--replica-of" not in (c.get("args") or []), where,
                        "the writer must not be a replica")
            writer_addr = f"{s['metadata']['name']}-0.{svc_name}:{PORT}"

        for where, dep in deps:
            spec = dep["spec"]
            self.expect((spec.get("replicas") or 0) >= 2, where, "want >= 2 replicas")
            c = self.workload(where, dep)
            data = self.mount_at(c, "/data")
            vols = {v["name"]: v for v in spec["template"]["spec"].get("volumes") or []}
            self.expect(data in vols and "emptyDir" in vols[data], where,
                        "/data is not an emptyDir")
            self.expect(self.arg(c, "--replica-of") == writer_addr, where,
                        f"--replica-of is {self.arg(c, '--replica-of')!r}, "
                        f"want {writer_addr!r}")
            self.expect((self.arg(c, "--db") or "").startswith("/data/"), where,
                        "--db is not under /data")
            labels = spec["template"]["metadata"]["labels"]
            headless = [n for n, (_, svc) in services.items()
                        if svc["spec"].get("clusterIP") == "None"
                        and selects(svc["spec"].get("selector"), labels)]
            self.expect(headless == ["mugshot"], where,
                        f"replicas must sit behind the headless Service 'mugshot', got {headless}")

    def workload(self, where, w, extra_volumes=()):
        spec = w["spec"]
        tmpl = spec["template"]
        labels = tmpl["metadata"].get("labels") or {}
        self.expect(selects(spec.get("selector", {}).get("matchLabels"), labels),
                    where, "selector.matchLabels do not match the pod labels")
        pod = tmpl["spec"]
        psc = pod.get("securityContext") or {}
        containers = pod.get("containers") or []
        self.expect(len(containers) == 1, where, "want exactly one container")
        c = containers[0] if containers else {}
        csc = c.get("securityContext") or {}
        self.expect(psc.get("runAsNonRoot") is True or csc.get("runAsNonRoot") is True,
                    where, "runAsNonRoot is not set")
        uid = csc.get("runAsUser", psc.get("runAsUser"))
        self.expect(uid in (None, UID), where, f"runAsUser {uid} != image USER {UID}")
        self.expect(csc.get("readOnlyRootFilesystem") is True, where,
                    "readOnlyRootFilesystem is not set")
        self.expect(csc.get("allowPrivilegeEscalation") is False, where,
                    "allowPrivilegeEscalation is not false")
        image = c.get("image", "")
        self.expect(image.split(":")[0] == IMAGE, where, f"image {image!r} is not {IMAGE}:TAG")
        self.expect(self.arg(c, "--listen") == f"0.0.0.0:{PORT}", where,
                    f"--listen is not 0.0.0.0:{PORT}")
        cports = [p.get("containerPort") for p in c.get("ports") or []]
        self.expect(cports == [PORT], where, f"container ports {cports} != [{PORT}]")
        for probe in ("livenessProbe", "readinessProbe"):
            p = c.get(probe) or {}
            self.expect((p.get("grpc") or {}).get("port") == PORT, where,
                        f"{probe} is not a gRPC probe on port {PORT}")
        res = c.get("resources") or {}
        for kind in ("cpu", "memory"):
            req = (res.get("requests") or {}).get(kind)
            lim = (res.get("limits") or {}).get(kind)
            if self.expect(req is not None and lim is not None, where,
                           f"{kind} request or limit missing"):
                try:
                    self.expect(quantity(req) <= quantity(lim), where,
                                f"{kind} request {req} > limit {lim}")
                except ValueError as e:
                    self.err(where, str(e))
        vols = {v["name"] for v in pod.get("volumes") or []} | set(extra_volumes)
        for m in c.get("volumeMounts") or []:
            self.expect(m.get("name") in vols, where,
                        f"volumeMount {m.get('name')} has no volume")
        if self.mount_at(c, "/data") is None:
            self.err(where, "nothing mounted at /data")
        return c

    @staticmethod
    def mount_at(c, path):
        for m in c.get("volumeMounts") or []:
            if m.get("mountPath") == path:
                return m.get("name")
        return None

    @staticmethod
    def arg(c, flag):
        args = [str(a) for a in c.get("args") or []]
        for i, a in enumerate(args):
            if a == flag and i + 1 < len(args):
                return args[i + 1]
            if a.startswith(flag + "="):
                return a.split("=", 1)[1]
        return None

    # --- compose and Containerfile ------------------------------------------

    def compose(self, doc):
        where = "compose.yaml"
        svcs = doc.get("services") or {}
        if not self.expect(len(svcs) == 1, where, "want one service"):
            return
        s = next(iter(svcs.values()))
        self.expect(str(s.get("image", "")).split(":")[0].endswith(IMAGE.split("/")[-1])
                    or "${MUGSHOT_IMAGE" in str(s.get("image", "")), where, "no mugshot image")
        named = set((doc.get("volumes") or {}).keys())
        data = [v for v in s.get("volumes") or [] if str(v).endswith(":/data")]
        self.expect(len(data) == 1 and str(data[0]).split(":")[0] in named, where,
                    "/data is not a named volume declared under volumes:")
        self.expect(f"127.0.0.1:{PORT}:{PORT}" in [str(p) for p in s.get("ports") or []],
                    where, f"port not published as 127.0.0.1:{PORT}")
        test = (s.get("healthcheck") or {}).get("test") or []
        self.expect("health" in test and test[:2] == ["CMD", "mugshot"], where,
                    "healthcheck is not `mugshot ... health`")

    def containerfile(self, text):
        where = "Containerfile"
        self.expect(re.search(r"^ARG BASE_IMAGE=debian:bookworm-slim$", text, re.M),
                    where, "no ARG BASE_IMAGE=debian:bookworm-slim")
        self.expect(len(re.findall(r"^FROM \$\{BASE_IMAGE\}", text, re.M)) == 2,
                    where, "want two stages FROM ${BASE_IMAGE}")
        m = re.search(r"^USER (\d+)(?::\d+)?$", text, re.M)
        self.expect(m and int(m.group(1)) == UID, where, f"USER is not numeric {UID}")
        self.expect(re.search(rf"^EXPOSE {PORT}$", text, re.M), where, f"no EXPOSE {PORT}")
        self.expect(re.search(r"^VOLUME /data$", text, re.M), where, "no VOLUME /data")
        self.expect(re.search(r"^HEALTHCHECK .*\n?.*\"mugshot\".*\"health\"", text, re.M),
                    where, "HEALTHCHECK does not run `mugshot health`")

    def flags_exist(self, docs, compose_doc, mugshotd):
        help_text = subprocess.run([mugshotd, "--help"], capture_output=True,
                                   text=True, timeout=60).stdout
        known = set(re.findall(r"(--[a-z0-9-]+)", help_text))
        used = set()
        for _, d in docs:
            for c in ((d.get("spec") or {}).get("template") or {}).get("spec", {}).get("containers", []):
                used |= {a for a in map(str, c.get("args") or []) if a.startswith("--")}
        for s in (compose_doc.get("services") or {}).values():
            used |= {a for a in map(str, s.get("command") or []) if a.startswith("--")}
        for flag in sorted(used):
            self.expect(flag.split("=")[0] in known, "mugshotd",
                        f"manifests pass {flag}, which `mugshotd --help` does not list")


def run(repo, mugshotd=None, mutate=None):
    k8s_dir = os.path.join(repo, "deploy", "k8s")
    files = sorted(f for f in os.listdir(k8s_dir)
                   if f.endswith(".yaml") and f != "kustomization.yaml")
    docs = [(f, d) for f in files for d in load_all(os.path.join(k8s_dir, f))]
    kustomization = load_all(os.path.join(k8s_dir, "kustomization.yaml"))[0]
    compose_doc = load_all(os.path.join(repo, "deploy", "compose.yaml"))[0]
    with open(os.path.join(repo, "deploy", "Containerfile"), encoding="utf-8") as f:
        containerfile = f.read()
    if mutate:
        docs, compose_doc, containerfile = mutate(copy.deepcopy(docs),
                                                  copy.deepcopy(compose_doc),
                                                  containerfile)
    c = Checker()
    c.k8s(docs, kustomization, files)
    c.compose(compose_doc)
    c.containerfile(containerfile)
    if mugshotd:
        c.flags_exist(docs, compose_doc, mugshotd)
    return c.errors, len(docs)


def _doc(docs, kind):
    return next(d for _, d in docs if d["kind"] == kind)


def _container(docs, kind):
    return _doc(docs, kind)["spec"]["template"]["spec"]["containers"][0]


def _drop_args(c, flag):
    args = c["args"]
    i = args.index(flag)
    del args[i:i + 2]


# Each entry breaks one relied-on field; the validator must notice.
MUTATIONS = {
    "replica without --replica-of":
        lambda d, co, cf: (_drop_args(_container(d, "Deployment"), "--replica-of"), (d, co, cf))[1],
    "selector mismatch":
        lambda d, co, cf: (_doc(d, "StatefulSet")["spec"]["selector"]["matchLabels"]
                           .update({"app.kubernetes.io/component": "x"}), (d, co, cf))[1],
    "probe on wrong port":
        lambda d, co, cf: (_container(d, "Deployment")["readinessProbe"]["grpc"]
                           .update({"port": 8080}), (d, co, cf))[1],
    "no memory limit":
        lambda d, co, cf: (_container(d, "StatefulSet")["resources"]["limits"]
                           .pop("memory"), (d, co, cf))[1],
    "root allowed":
        lambda d, co, cf: (_doc(d, "Deployment")["spec"]["template"]["spec"]
                           ["securityContext"].pop("runAsNonRoot"), (d, co, cf))[1],
    "writer data on emptyDir mount name":
        lambda d, co, cf: (_container(d, "StatefulSet")["volumeMounts"][0]
                           .update({"name": "tmp"}), (d, co, cf))[1],
    "compose port on all interfaces":
        lambda d, co, cf: (next(iter(co["services"].values())).update(
            {"ports": [f"{PORT}:{PORT}"]}), (d, co, cf))[1],
    "image runs as root":
        lambda d, co, cf: (d, co, cf.replace(f"USER {UID}", "USER 0")),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--repo", default=os.path.normpath(os.path.join(here, "..", "..")))
    ap.add_argument("--mugshotd")
    ap.add_argument("--self-test", action="store_true")
    a = ap.parse_args()

    if a.self_test:
        errors, _ = run(a.repo)
        if errors:
            print("self-test: the unmodified manifests already fail:\n  " + "\n  ".join(errors))
            return 1
        missed = []
        for name, mutate in MUTATIONS.items():
            errs, _ = run(a.repo, mutate=mutate)
            print(f"self-test: {name}: {len(errs)} problem(s) reported"
                  + (f" ({errs[0]})" if errs else ""))
            if not errs:
                missed.append(name)
        if missed:
            print("self-test: NOT detected: " + ", ".join(missed))
            return 1
        print(f"self-test: all {len(MUTATIONS)} broken variants detected")
        return 0

    errors, ndocs = run(a.repo, mugshotd=a.mugshotd)
    for e in errors:
        print(e)
    if errors:
        return 1
    print(f"validate_manifests: {ndocs} Kubernetes objects, compose.yaml and "
          f"Containerfile OK" + (" (flags checked against mugshotd --help)" if a.mugshotd else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
