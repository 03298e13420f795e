"""A real-time cell: the safety runtime on the wall clock (:mod:`hrcsafe.cell.live`), its
configuration (:mod:`hrcsafe.cell.config`), skeleton publishers that play recorded people as
cameras (:mod:`hrcsafe.cell.publisher`) and shadow mode (:mod:`hrcsafe.cell.shadow`)."""
