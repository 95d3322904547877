"""`imlectl data ...`: get, make and prepare datasets."""

from __future__ import annotations

import typer

from imlectl.cli import data_download, data_eth_ucy, data_generate, data_inspect, data_prepare

app = typer.Typer(help="Download, generate, import and prepare datasets.", no_args_is_help=True)
app.add_typer(data_generate.app, name="generate")
app.add_typer(data_download.download_app, name="download")
app.add_typer(data_download.import_app, name="import")
app.add_typer(data_prepare.app, name="prepare")
data_download.download_app.command("eth-ucy")(data_eth_ucy.download)
data_prepare.app.command("eth-ucy")(data_eth_ucy.prepare)
app.command("inspect")(data_inspect.inspect)
