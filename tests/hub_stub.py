"""A small local stand-in for the Hugging Face Hub HTTP API, for offline push tests.

It answers what ``huggingface_hub`` needs to create a repo and upload files in a commit
(``api/repos/create``, ``preupload`` answering "regular" for every file, ``commit`` with an
NDJSON body, ``validate-yaml`` for a README's metadata, ``tag``, ``branch``) and keeps the committed files in memory::

    with HubStub() as hub:
        monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)   # before huggingface_hub reads it
        ...push...
        hub.files["user/repo"]["README.md"]  # bytes

Use with ``HF_TOKEN`` set to any string. ``huggingface_hub`` reads its endpoint at import
time, so the push must run in a subprocess started with ``HF_ENDPOINT`` set, or the
``huggingface_hub.constants`` must be patched (see :func:`patched_endpoint`).
"""

from __future__ import annotations

import base64
import contextlib
import json
import re
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

_REPO = r"(?P<type>models|datasets|spaces)/(?P<repo>[^/]+/[^/]+)"


class _Handler(BaseHTTPRequestHandler):
    server: _Server

    def log_message(self, *args):  # quiet
        pass

    def _body(self) -> bytes:
        n = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(n) if n else b""

    def _json(self, obj, status: int = 200):
        data = json.dumps(obj).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_POST(self):
        path = self.path.split("?")[0]
        body = self._body()
        hub = self.server
        if hub.refuse is not None and path.startswith("/api/"):  # a hub that says no: 401, 403, 503, ...
            hub.requests.append(("refused", path))
            return self._json({"error": f"stub: refused with {hub.refuse}"}, hub.refuse)
        if path == "/api/repos/create":
            req = json.loads(body or b"{}")
            name = req.get("name")
            org = req.get("organization") or "user"
            repo_id = name if "/" in name else f"{org}/{name}"
            hub.files.setdefault(repo_id, {})
            hub.requests.append(("create", repo_id))
            prefix = "" if req.get("type", "model") == "model" else f"{req['type']}s/"
            return self._json({"url": f"{hub.endpoint}/{prefix}{repo_id}", "name": repo_id, "id": repo_id})
        if path == "/api/validate-yaml":  # create_commit checks a README.md's metadata here
            hub.requests.append(("validate-yaml", None))
            return self._json({"errors": [], "warnings": []})
        m = re.fullmatch(rf"/api/{_REPO}/preupload/(?P<rev>.+)", path)
        if m:
            req = json.loads(body or b"{}")
            hub.requests.append(("preupload", m["repo"]))
            return self._json({"files": [{"path": f["path"], "uploadMode": "regular", "shouldIgnore": False}
                                         for f in req.get("files", [])]})
        m = re.fullmatch(rf"/api/{_REPO}/commit/(?P<rev>.+)", path)
        if m:
            store = hub.files.setdefault(m["repo"], {})
            for line in body.splitlines():
                if not line.strip():
                    continue
                item = json.loads(line)
                if item.get("key") == "file":
                    v = item["value"]
                    store[v["path"]] = base64.b64decode(v["content"]) if v.get("encoding") == "base64" else v["content"].encode()
                elif item.get("key") == "deletedFile":
                    store.pop(item["value"]["path"], None)
            hub.requests.append(("commit", m["repo"]))
            prefix = "" if m["type"] == "models" else f"{m['type']}/"
            return self._json({"commitUrl": f"{hub.endpoint}/{prefix}{m['repo']}/commit/{'0' * 40}",
                               "commitOid": "0" * 40, "success": True})
        m = re.fullmatch(rf"/api/{_REPO}/(?P<what>tag|branch)/(?P<rev>.+)", path)
        if m:
            hub.requests.append((m["what"], m["repo"]))
            return self._json({})
        return self._json({"error": f"stub: no route POST {path}"}, 404)

    def do_DELETE(self):
        path = self.path.split("?")[0]
        m = re.fullmatch(rf"/api/{_REPO}/tag/(?P<tag>[^/]+)", path)
        if m:
            self.server.requests.append(("delete-tag", m["repo"]))
            return self._json({})
        return self._json({"error": f"stub: no route DELETE {path}"}, 404)

    def do_GET(self):
        path = self.path.split("?")[0]
        m = re.fullmatch(rf"/api/{_REPO}(?:/revision/(?P<rev>.+))?", path)
        if m and m["repo"] in self.server.files:
            files = [{"rfilename": p} for p in self.server.files[m["repo"]]]
            return self._json({"id": m["repo"], "sha": "0" * 40, "siblings": files, "private": False})
        return self._json({"error": f"stub: no route GET {path}"}, 404)


class _Server(ThreadingHTTPServer):
    files: dict[str, dict[str, bytes]]
    requests: list
    endpoint: str
    refuse: int | None


class HubStub(contextlib.AbstractContextManager):
    """Run the stub on 127.0.0.1 on a free port for the duration of a ``with`` block."""

    def __init__(self, refuse: int | None = None):
        """``refuse``: answer every API POST with this HTTP status (401: a bad token, 403: a repo of
        another owner, 503: the hub down) instead of serving it."""
        self.server = _Server(("127.0.0.1", 0), _Handler)
        self.server.files, self.server.requests, self.server.refuse = {}, [], refuse
        self.endpoint = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.server.endpoint = self.endpoint
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    @property
    def files(self) -> dict[str, dict[str, bytes]]:
        return self.server.files

    @property
    def requests(self) -> list:
        return self.server.requests

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()
        return False


@contextlib.contextmanager
def patched_endpoint(monkeypatch, endpoint: str, token: str = "hf_stub_token"):
    """Point an already-imported ``huggingface_hub`` at ``endpoint`` (monkeypatch-scoped)."""
    from huggingface_hub import constants

    monkeypatch.setenv("HF_ENDPOINT", endpoint)
    monkeypatch.setenv("HF_TOKEN", token)
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setattr(constants, "ENDPOINT", endpoint)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    from huggingface_hub import hf_api

    # module-level helpers (e.g. RepoCard.push_to_hub -> upload_file) use an HfApi built at import
    monkeypatch.setattr(hf_api.api, "endpoint", endpoint)
    monkeypatch.setattr(constants, "HUGGINGFACE_CO_URL_TEMPLATE", endpoint + "/{repo_id}/resolve/{revision}/{filename}")
    yield
