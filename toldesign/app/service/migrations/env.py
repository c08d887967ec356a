"""Alembic's environment for the service's store: run by `Store.migrate` on the connection
it passes (``config.attributes["connection"]``), against the ORM's tables (`store.Base`),
so `alembic revision --autogenerate` compares the two. Importing this file outside a
migration (as pytest's doctest collection does) does nothing."""

from alembic import context

from toldesign.app.service.store import Base


def run() -> None:
    connection = context.config.attributes["connection"]
    context.configure(connection=connection, target_metadata=Base.metadata,
                      render_as_batch=True)  # SQLite alters a table by copying it
    with context.begin_transaction():
        context.run_migrations()


if hasattr(context, "config"):  # inside a migration: the proxy is set
    run()
