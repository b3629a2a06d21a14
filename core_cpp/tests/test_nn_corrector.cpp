// The learned corrector (nn_corrector.hpp), the feature builder (nn_features.hpp) and the
// achieved-dv estimate (arc_estimate.hpp), in the flight-software tick. Uses the shipped
// models (ground/data/models/{lstm,gru}/flight.blob, read once before the counted part).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "fsw_test_support.hpp"
#include "cubecorr/arc_estimate.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/nn_corrector.hpp"
#include "cubecorr/nn_features.hpp"

using namespace cubecorr;
using cubecorr_test::run_events;

namespace {

constexpr double kDeg = kPi / 180.0;

std::vector<std::uint8_t> read_file(const std::string& path) {
  std::vector<std::uint8_t> out;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return out;
  std::uint8_t buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.insert(out.end(), buf, buf + n);
  std::fclose(f);
  return out;
}

std::vector<std::uint8_t> shipped_blob(const char* cell) {
  return read_file(std::string(CUBECORR_SOURCE_DIR) + "/ground/data/models/" + cell +
                   "/flight.blob");
}

MeanElements mean(double alt_km, double i_deg, double raan_deg, double u_deg) {
  MeanElements m;
  m.a = kREarth + alt_km * 1e3;
  m.ey = 0.001;
  m.i = i_deg * kDeg;
  m.raan = raan_deg * kDeg;
  m.u = u_deg * kDeg;
  return m;
}

// A corrector that flies the plan and keeps what the tick offered at each arc decision.
class Recorder final : public Corrector {
 public:
  static constexpr int kMax = 64;
  Status decide(const DecisionInput& in, Adjustment* out) noexcept override {
    *out = Adjustment{};
    if (in.before_arc && n < kMax) {
      have[n] = in.have_last_achieved;
      achieved[n] = in.last_achieved_dv_rtn_mps;
      cmd[n] = in.last_cmd_dv_rtn_mps;
      to_burn[n] = in.time_to_next_burn_s;
      ++n;
    }
    return Status::kOk;
  }
  const char* name() const noexcept override { return "recorder"; }
  int n{0};
  bool have[kMax]{};
  Vec3 achieved[kMax]{};
  Vec3 cmd[kMax]{};
  double to_burn[kMax]{};
};

FswConfig config() {
  FswConfig c;
  c.planner.mass_kg = 12.0;
  c.planner.thrust_n = 0.05;
  c.planner.isp_s = 220.0;
  return c;
}

PlanRequest request() {
  PlanRequest r;
  r.initial = mean(747.0, 98.38, 30.0, 0.0);
  r.target = mean(750.0, 98.40, 30.5, 60.0);
  r.window_s = 30.0 * 86400.0;
  return r;
}

Status start(FlightSoftware* f, Corrector* c) {
  const Status s = f->init(config(), c);
  return ok(s) ? cubecorr_test::start_at(f, request()) : s;
}

}  // namespace

TEST_CASE("tick: the achieved-dv estimate, next waypoint and time to burn reach the corrector") {
  auto f = std::make_unique<FlightSoftware>();
  auto rec = std::make_unique<Recorder>();
  REQUIRE(start(f.get(), rec.get()) == Status::kOk);
  REQUIRE(run_events(f.get()) > 8);
  REQUIRE(rec->n > 8);
  CHECK_FALSE(rec->have[0]);  // nothing flown before the first arc
  int compared = 0;
  for (int k = 1; k < rec->n; ++k) {
    CHECK(rec->to_burn[k] == doctest::Approx(10.0).epsilon(1e-6));  // decision_lead_s
    if (!rec->have[k]) continue;
    // No fixes: the EKF flies the commanded thrust exactly, so the estimate sees no execution
    // error; what is left is the planner model's own mismatch over the arc.
    CHECK((rec->achieved[k] - rec->cmd[k]).norm() < 0.05 * rec->cmd[k].norm());
    ++compared;
  }
  CHECK(compared >= rec->n - 3);
}

TEST_CASE("nn_features: layout, units and refusals") {
  Plan plan{};
  plan.n_arcs = 1;
  plan.arcs[0].dv_rtn_mps = Vec3(0.0, 1.5, 0.0);
  DecisionInput in{};
  double x[kNnFeatures];
  CHECK(nn_features(in, x) == Status::kFswBadArgument);  // no plan
  in.plan = &plan;
  in.before_arc = true;
  in.arc_index = 0;
  in.planned = mean(750.0, 98.4, 30.0, 10.0);
  in.estimate = in.planned;
  in.estimate.a += 250.0;
  in.estimate.u += 1e-4;
  in.next_waypoint = in.planned;
  in.next_waypoint.i += 2e-4;
  in.time_to_next_burn_s = 10.0;
  in.time_to_window_end_s = 2.0 * 86400.0;
  in.bias_rad = CorrVec2(1e-3, -2e-3);
  in.bias_sigma_rad = CorrVec2(5e-3, 5e-3);
  in.last_cmd_dv_rtn_mps = Vec3(0.0, -1.0, 0.1);
  in.have_last_achieved = true;
  in.last_achieved_dv_rtn_mps = Vec3(0.01, -0.98, 0.12);
  in.next_arc_dv_rtn_mps = plan.arcs[0].dv_rtn_mps;
  REQUIRE(nn_features(in, x) == Status::kOk);
  CHECK(x[0] == doctest::Approx(0.25));    // da [km]
  CHECK(x[5] == doctest::Approx(0.1));     // du [mrad]
  CHECK(x[9] == doctest::Approx(0.2));     // waypoint di [mrad]
  CHECK(x[12] == doctest::Approx(0.01));   // time to burn [ks]
  CHECK(x[13] == doctest::Approx(1.0));    // bias [mrad]
  CHECK(x[16] == doctest::Approx(5.0));
  CHECK(x[18] == doctest::Approx(-1.0));
  CHECK(x[21] == doctest::Approx(-0.98));
  CHECK(x[23] == doctest::Approx(2.0));    // days to the end
  CHECK(x[25] == doctest::Approx(1.5));
  CHECK(std::string(nn_feature_name(23)) == "t_to_end_days");
  CHECK(std::string(nn_feature_name(kNnFeatures)).empty());
  in.have_last_achieved = false;
  REQUIRE(nn_features(in, x) == Status::kOk);
  CHECK(x[20] == 0.0);
  in.mass_kg = 12.0;
  in.estimate.a = std::nan("");
  CHECK(nn_features(in, x) == Status::kNonFinite);
}

TEST_CASE("NnCorrector: shipped blobs load, no heap in a 30-day closed loop, the cap holds") {
  for (const char* cell : {"lstm", "gru"}) {
    CAPTURE(cell);
    const std::vector<std::uint8_t> blob = shipped_blob(cell);
    REQUIRE_MESSAGE(!blob.empty(), "shipped model missing: ground/data/models/", cell);
    auto nn = std::make_unique<NnCorrector>();
    auto f = std::make_unique<FlightSoftware>();
    long allocs = cubecorr_test::count_allocations([&] {
      REQUIRE(nn->init(blob.data(), blob.size(), NnCorrectorConfig{}) == Status::kOk);
    });
    CHECK(allocs == 0);
    CHECK(std::string(nn->name()) == cell);
    int commands = 0;
    allocs = cubecorr_test::count_allocations([&] {
      REQUIRE(start(f.get(), nn.get()) == Status::kOk);
      commands = run_events(f.get());
    });
    CHECK(allocs == 0);
    CHECK(commands > 8);
    CHECK(f->counters().corrector_failures == 0);
    CHECK(nn->network().counters().steps == static_cast<std::uint32_t>(commands));
    CHECK(f->counters().dv_corrections_mps > 0.0);

    // A coast decision neither steps the network nor changes the plan.
    Plan plan{};
    plan.n_arcs = 1;
    plan.arcs[0].dv_rtn_mps = Vec3(0.0, 1.0, 0.0);
    DecisionInput in{};
    in.plan = &plan;
    in.planned = mean(750.0, 98.4, 30.0, 10.0);
    in.estimate = in.planned;
    in.arc_index = 0;
    Adjustment adj{};
    const std::uint32_t steps = nn->network().counters().steps;
    REQUIRE(nn->decide(in, &adj) == Status::kOk);
    CHECK(nn->network().counters().steps == steps);
    CHECK(adj.dv_correction_rtn_mps.norm() == 0.0);
    // An estimate far outside the training data: the correction stays within the cap.
    in.before_arc = true;
    in.estimate.a += 5.0e5;
    REQUIRE(nn->decide(in, &adj) == Status::kOk);
    CHECK(adj.dv_correction_rtn_mps.norm() <= 1.0 + 0.5 + 1e-12);
  }
}

TEST_CASE("NnCorrector: a corrupted blob or a network of the wrong shape is refused") {
  std::vector<std::uint8_t> blob = shipped_blob("lstm");
  REQUIRE(!blob.empty());
  auto nn = std::make_unique<NnCorrector>();
  blob[200] ^= 0x10;
  CHECK(nn->init(blob.data(), blob.size(), NnCorrectorConfig{}) == Status::kNnBlobBadCrc);
  CHECK(nn->init(blob.data(), 10, NnCorrectorConfig{}) == Status::kNnBlobTruncated);
  NnCorrectorConfig bad;
  bad.cap_abs_mps = -1.0;
  blob[200] ^= 0x10;
  CHECK(nn->init(blob.data(), blob.size(), bad) == Status::kFswBadConfig);
  DecisionInput in{};
  Adjustment adj{};
  Plan plan{};
  in.plan = &plan;
  CHECK(nn->decide(in, &adj) == Status::kNnNotLoaded);
}

namespace {

// The residual form against its definition: at every decision of a closed loop it asks the
// residual NnCorrector, a FeedbackCorrector and a direct NnCorrector of the same blob (its own
// recurrent state, stepped at the same decisions), and checks residual == feedback + direct.
// Flies feedback's answer, so the loop is the feedback loop. The shipped blobs hold their
// timing output at exactly 0 since session 11 (export.json "dropped_outputs"), so here the
// timing sum is 0 = 0 + 0; tests/test_residual.py checks it with a nonzero timing output.
class ResidualCheck final : public Corrector {
 public:
  ResidualCheck(NnCorrector* residual, FeedbackCorrector* fb, NnCorrector* direct)
      : residual_(residual), fb_(fb), direct_(direct) {}
  Status decide(const DecisionInput& in, Adjustment* out) noexcept override {
    Adjustment r{}, d{};
    Status s = residual_->decide(in, &r);
    if (!ok(s)) return s;
    s = fb_->decide(in, out);
    if (!ok(s)) return s;
    s = direct_->decide(in, &d);
    if (!ok(s)) return s;
    ++decisions;
    if (in.before_arc && !in.trim) ++arc_decisions;
    const Vec3 want = out->dv_correction_rtn_mps + d.dv_correction_rtn_mps;
    if (!(r.dv_correction_rtn_mps == want) ||
        r.timing_shift_s != out->timing_shift_s + d.timing_shift_s ||
        r.request_replan != out->request_replan || r.coast_burn != out->coast_burn ||
        r.predicted_miss_m != out->predicted_miss_m) {
      ++mismatches;
    }
    if (in.before_arc && d.dv_correction_rtn_mps.norm() > 0.0) ++network_nonzero;
    return Status::kOk;
  }
  const char* name() const noexcept override { return "residual-check"; }
  int decisions{0}, arc_decisions{0}, mismatches{0}, network_nonzero{0};

 private:
  NnCorrector* residual_;
  FeedbackCorrector* fb_;
  NnCorrector* direct_;
};

}  // namespace

TEST_CASE("NnCorrector residual: feedback's answer plus the network's, no heap in a closed loop") {
  const std::vector<std::uint8_t> blob = shipped_blob("lstm");
  REQUIRE(!blob.empty());
  auto residual = std::make_unique<NnCorrector>();
  auto direct = std::make_unique<NnCorrector>();
  auto fb = std::make_unique<FeedbackCorrector>();
  auto f = std::make_unique<FlightSoftware>();
  NnCorrectorConfig rc;
  rc.residual = true;
  rc.feedback.replan_threshold_m = 400.0;  // a non-default setting reaches the owned feedback
  FeedbackConfig fc = rc.feedback;
  long allocs = cubecorr_test::count_allocations([&] {
    REQUIRE(residual->init(blob.data(), blob.size(), rc) == Status::kOk);
    REQUIRE(direct->init(blob.data(), blob.size(), NnCorrectorConfig{}) == Status::kOk);
    REQUIRE(fb->init(fc) == Status::kOk);
  });
  CHECK(allocs == 0);
  CHECK(residual->residual());
  CHECK(!direct->residual());
  CHECK(std::string(residual->name()) == "lstm");
  ResidualCheck check(residual.get(), fb.get(), direct.get());
  // (The trims in the reserve need the ground's target model: tests/test_residual.py flies
  // them, zero network == feedback bit for bit.)
  const FswConfig cfg = config();
  allocs = cubecorr_test::count_allocations([&] {
    REQUIRE(f->init(cfg, &check) == Status::kOk);
    REQUIRE(cubecorr_test::start_at(f.get(), request()) == Status::kOk);
    REQUIRE(run_events(f.get()) > 8);
  });
  CHECK(allocs == 0);
  CHECK(f->counters().corrector_failures == 0);
  CHECK(check.arc_decisions > 8);
  CHECK(check.decisions > check.arc_decisions);  // coast decisions were compared too
  CHECK(check.network_nonzero > 0);              // the sum is not feedback + 0
  CHECK(check.mismatches == 0);
  CHECK(residual->network().counters().steps == direct->network().counters().steps);

  // A bad feedback setting is refused at init.
  NnCorrectorConfig bad = rc;
  bad.feedback.replan_threshold_m = -1.0;
  CHECK(residual->init(blob.data(), blob.size(), bad) != Status::kOk);
}
