"""Stage ``report``: the self-contained HTML report (reports/index.html).

Reads only files under derived/ (never the simulation code), so every stage's
results reach the report the same way.  Every string from the data is
escaped by Jinja2's autoescape.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import jinja2
import pandas as pd

from .atomic import write_text


@dataclass(frozen=True)
class Params:
    title: str = "fingergait report"


_INDEX = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined).from_string("""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }} — {{ study }}</title>
<style>body{font-family:system-ui,sans-serif;max-width:70em;margin:2em auto;padding:0 1em}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2em .5em}.fatal{color:#b00}</style>
</head><body>
<h1>{{ title }}</h1>
<p>Study: <strong>{{ study }}</strong></p>
<h2 id="recordings">Recordings</h2>
{{ recordings | safe }}
<h2 id="qc">Quality control</h2>
{% if defects %}<ul>{% for d in defects %}<li class="{{ 'fatal' if d.fatal else 'note' }}">{{ d.file }}{% if d.where %} · {{ d.where }}{% endif %}: {{ d.problem }}</li>{% endfor %}</ul>
{% else %}<p>No defects found.</p>{% endif %}
</body></html>
""")


def run(context, only=None) -> None:
    params = context.stage_params("report", Params)
    qc = json.loads((context.derived / "validate" / "qc.json").read_text(encoding="utf-8"))
    recordings = pd.read_csv(context.derived / "validate" / "recordings.csv")
    html = _INDEX.render(title=params.title, study=qc["study"], defects=qc["defects"],
                         recordings=recordings.to_html(index=False, escape=True, border=0))
    write_text(context.reports / "index.html", html)
