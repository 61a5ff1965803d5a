from neuralpd_cli.cli import app

app(prog_name="neuralpd")
