# Frozen clubSandwich oracle for BezierRegression(cov_type="cluster-cr2") (tests/test_oracles.py).
#
# The multivariate OLS of the control points written as R's stacked lm: one
# row per trial and coordinate, coordinate-specific coefficients.  Clusters
# are the subjects.  Writes clubsandwich_oracle.json: the CR2 covariance
# (Bell and McCaffrey) and, per term, the HTZ Wald test (Pustejovsky and
# Tipton 2018): F statistic, delta, numerator and denominator df, p-value.
#
# Run from this folder: Rscript clubsandwich_oracle.R  (R 4.2.2, clubSandwich 0.5.8, jsonlite)
suppressPackageStartupMessages({library(clubSandwich); library(jsonlite)})
d <- read.csv("mixed_data.csv", stringsAsFactors = TRUE)
coords <- c("P1_x", "P1_y", "P1_z")
long <- do.call(rbind, lapply(seq_along(coords), function(j)
  data.frame(d[, c("trial", "subject", "A", "B", "height")], coord = coords[j], y = d[[coords[j]]])))
long$coord <- factor(long$coord, levels = coords)
fit <- lm(y ~ 0 + coord + coord:(A + B + height), data = long)
V <- vcovCR(fit, cluster = long$subject, type = "CR2")
nm <- names(coef(fit))
terms <- list(Intercept = grep("^coordP1_.$", nm), A = grep(":A", nm), B = grep(":B", nm),
              height = grep(":height", nm))
tests <- lapply(terms, function(idx) {
  w <- Wald_test(fit, constraints = constrain_zero(idx), vcov = V, test = c("HTZ", "Naive-F"))
  list(Fstat = w$Fstat, delta = w$delta, df_num = w$df_num, df_denom = w$df_denom, p = w$p_val,
       test = as.character(w$test))
})
out <- list(coef_names = nm, coef = unname(coef(fit)), vcov_CR2 = unname(as.matrix(V)),
            tests = tests,
            versions = list(R = R.version.string, clubSandwich = as.character(packageVersion("clubSandwich"))))
writeLines(toJSON(out, digits = NA, auto_unbox = TRUE, pretty = TRUE), "clubsandwich_oracle.json")
