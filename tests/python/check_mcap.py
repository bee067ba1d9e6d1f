"""An independent reading of a clearance MCAP recording with the Python `mcap` package (Foxglove's
reference reader), for tests/tests/record.rs. Prints one JSON object: the channels with their schema
and encodings, per topic the message count, the seqs, the fields of its first message and whether
log times never go backwards (and, where its messages carry them, the arm counts seen and, for a
foxglove.SceneUpdate, the entity ids and texts seen), the attachment and metadata names, and whether
the file was complete.

    .venv-test/bin/python tests/python/check_mcap.py FILE [--stream]

--stream reads without the summary section (a file cut short by a crash has none) and stops at the
first incomplete record.
"""
import json
import sys

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader


def number(word):
    try:
        float(word)
        return True
    except ValueError:
        return False


def main():
    path = sys.argv[1]
    stream = "--stream" in sys.argv[2:]
    out = {"channels": {}, "topics": {}, "attachments": [], "metadata": [], "complete": True, "error": None}
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True) if stream else make_reader(f, validate_crcs=True)
        last_log = {}
        try:
            # File order: the log-time check must see the order the recorder wrote.
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                out["channels"][channel.topic] = {
                    "schema": schema.name if schema else "",
                    "schema_encoding": schema.encoding if schema else "",
                    "message_encoding": channel.message_encoding,
                    "schema_is_json": bool(schema) and isinstance(json.loads(schema.data), dict),
                }
                t = out["topics"].setdefault(channel.topic, {"count": 0, "seqs": [], "log_time_monotonic": True})
                t["count"] += 1
                body = json.loads(message.data)
                if t["count"] == 1 and isinstance(body, dict):
                    t["fields"] = sorted(body)
                if "seq" in body:
                    t["seqs"].append(body["seq"])
                if isinstance(body, dict) and "arm_count" in body:
                    counts = t.setdefault("arm_counts", [])
                    if body["arm_count"] not in counts:
                        counts.append(body["arm_count"])
                if isinstance(body, dict) and isinstance(body.get("entities"), list):
                    ids = t.setdefault("entity_ids", [])
                    texts = t.setdefault("texts", [])
                    for e in body["entities"]:
                        if e.get("id") not in ids:
                            ids.append(e.get("id"))
                        for x in e.get("texts", []):
                            # Just the words (the distances change every message).
                            w = " ".join(p for p in x.get("text", "").split() if not number(p) and p != "m")
                            if w not in texts and len(texts) < 50:
                                texts.append(w)
                if message.log_time < last_log.get(channel.id, 0):
                    t["log_time_monotonic"] = False
                last_log[channel.id] = message.log_time
        except (McapError, EOFError, ValueError) as e:
            out["complete"] = False
            out["error"] = f"{type(e).__name__}: {e}"
        if not stream:
            for a in reader.iter_attachments():
                out["attachments"].append(a.name)
            for m in reader.iter_metadata():
                out["metadata"].append({"name": m.name, "metadata": dict(m.metadata)})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
