# Frozen nlme oracle for orientreg.MixedBezierRegression (tests/test_oracles.py).
#
# The multivariate mixed model of the control points, written as R's stacked
# (long) model: one row per trial and coordinate, coordinate-specific fixed
# effects, unstructured person and cell covariances (pdSymm) and an
# unstructured residual covariance (varIdent x corSymm within the trial).
# Writes nlme_oracle.json: REML and ML fits (fixed effects, standard errors,
# the three covariance matrices, log-likelihood) of ~ C(A) * C(B) + height
# with sum contrasts, and anova(fit, type = "marginal") of the REML fit.
#
# Run from this folder: Rscript nlme_oracle.R   (R 4.2.2, nlme 3.1-162, jsonlite)
suppressPackageStartupMessages({library(nlme); library(jsonlite)})
d <- read.csv("mixed_data.csv", stringsAsFactors = TRUE)
coords <- c("P1_x", "P1_y", "P1_z")
long <- do.call(rbind, lapply(seq_along(coords), function(j)
  data.frame(d[, c("trial", "subject", "cell", "A", "B", "height")],
             coord = coords[j], k = j, y = d[[coords[j]]])))
long <- long[order(long$trial, long$k), ]
long$coord <- factor(long$coord, levels = coords)
long$trial <- factor(long$trial)
ctl <- lmeControl(maxIter = 500, msMaxIter = 500, niterEM = 100, tolerance = 1e-10,
                  returnObject = TRUE)
fit1 <- function(method) {
  lme(y ~ 0 + coord + coord:(A * B + height), data = long,
      random = list(subject = pdSymm(~ 0 + coord), cell = pdSymm(~ 0 + coord)),
      weights = varIdent(form = ~ 1 | coord),
      correlation = corSymm(form = ~ k | subject/cell/trial),
      contrasts = list(A = "contr.sum", B = "contr.sum"),
      method = method, control = ctl)
}
covs <- function(f) {
  vc <- pdMatrix(f$modelStruct$reStruct)
  sdv <- f$sigma * coef(f$modelStruct$varStruct, unconstrained = FALSE, allCoef = TRUE)[coords]
  R <- corMatrix(f$modelStruct$corStruct)[[1]]
  list(subject = unname(vc$subject * f$sigma^2), cell = unname(vc$cell * f$sigma^2),
       resid = unname(diag(sdv) %*% R %*% diag(sdv)))
}
out <- list()
for (method in c("REML", "ML")) {
  f <- fit1(method)
  cv <- covs(f)
  out[[method]] <- list(
    fixef = as.list(fixef(f)), se = as.list(sqrt(diag(vcov(f)))),
    cov_subject = cv$subject, cov_cell = cv$cell, cov_resid = cv$resid,
    loglik = as.numeric(logLik(f)))
  if (method == "REML") {
    a <- anova(f, type = "marginal")
    out$anova_marginal <- list(term = rownames(a), numDF = a$numDF, denDF = a$denDF,
                               F = a[["F-value"]], p = a[["p-value"]])
    out$vcov_REML <- unname(vcov(f))
    out$fixef_names <- names(fixef(f))
  }
}
out$versions <- list(R = R.version.string, nlme = as.character(packageVersion("nlme")))
writeLines(toJSON(out, digits = NA, auto_unbox = TRUE, pretty = TRUE), "nlme_oracle.json")
