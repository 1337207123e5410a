"""The report: certificates from the evidence (the top layer of :mod:`hcmpc.certificates`).

The certificate and report types (:mod:`~hcmpc.certificates.report.report`), one function per
paper result (:mod:`~hcmpc.certificates.report.theorems`), the certificates, constants and
bounds of one ``(N, Ntilde)`` (:mod:`~hcmpc.certificates.report.assemble`), the assumptions
they rest on (:mod:`~hcmpc.certificates.report.assumptions`) and the text and HTML renderings
(:mod:`~hcmpc.certificates.report.render`). :func:`hcmpc.certificates.certify` orchestrates
them.
"""
