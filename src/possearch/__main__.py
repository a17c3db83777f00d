from possearch.cli import run

run()
