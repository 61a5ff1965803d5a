"""What a run leaves behind besides its log: the writers fed block by block (run_outputs.py), summary.csv
and the per-step export table (tables.py), weights.json (weights.py), the rerun recording (rerun_file.py)
and the reports' pages from their Jinja2 templates (html_page.py, markdown_page.py, templates/). The folder
itself is neuralpd/rundir's, log.mcap neuralpd/log's."""
