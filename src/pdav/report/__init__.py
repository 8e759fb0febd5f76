"""The reproduction report: studies, caching and the self-contained HTML page."""

from .model import Figure, Finding, Row, Section
from .reproduce import ReproduceResult, reproduce

__all__ = ["Figure", "Finding", "Row", "Section", "ReproduceResult", "reproduce"]
