"""The dashboard: a FastAPI app (``web.app.create_app``) and its page (``web/static``)."""
