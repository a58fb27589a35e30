// The one home of every parameter: the study file's defaults and ranges are
// the library's (io/config.cpp binds its keys to the library structs), and
// io/study_params turns a study into library parameters. These tests fail if
// a default or a range is written a second time and drifts.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "grains/params.hpp"
#include "grains/protocols/biaxial.hpp"
#include "grains/protocols/preparation.hpp"
#include "io/config.hpp"
#include "io/study_params.hpp"

namespace grains::io {
namespace {

TEST(StudyParams, DefaultStudyGivesTheLibraryDefaults) {
  const Study s = default_study();
  EXPECT_EQ(contact_params(s), ContactParams{});
  EXPECT_EQ(integration_params(s), IntegrationParams{});
  EXPECT_EQ(preparation_params(s), PreparationParams{});
  // The preparation's closing friction is the tests' contact.mu.
  EXPECT_EQ(preparation_params(s).mu_test, ContactParams{}.mu);
}

TEST(StudyParams, EveryStageKindDefaultsToTheLibraryStageSpec) {
  for (const auto& [kind, name] : EnumNames<StageKind>::values) {
    const Study s = parse_study("[[stage]]\nkind = \"" + std::string(name) + "\"\n");
    ASSERT_EQ(s.stages.size(), 1u);
    StageSpec expected;
    expected.kind = kind;
    EXPECT_EQ(stage_spec(s, 0), expected) << name;
  }
}

// The documented default of each key (study_keys(), which docs/config.md
// must match: ConfigKeys.DocumentedInConfigMd) is the library field's default.
TEST(StudyParams, DocumentedDefaultsAreTheLibraryFieldDefaults) {
  const auto default_of = [](const std::string& section, const std::string& name) {
    for (const KeyInfo& k : study_keys()) {
      if (k.section == section && k.name == name) return k.default_value;
    }
    ADD_FAILURE() << "no key " << section << "." << name;
    return std::string();
  };
  const StageSpec st;
  const IntegrationParams ip;
  const PreparationParams pp;
  const ContactParams cp;
  EXPECT_EQ(std::stod(default_of("contact", "mu")), cp.mu);
  EXPECT_EQ(std::stod(default_of("contact", "zeta")), cp.zeta);
  EXPECT_EQ(std::stod(default_of("contact", "wall_mu")), cp.wall_mu);
  EXPECT_EQ(std::stod(default_of("contact", "kappa")), cp.kn / pp.pressure);
  EXPECT_EQ(std::stod(default_of("contact", "kt_ratio")), cp.kt / cp.kn);
  EXPECT_EQ(default_of("contact", "lever_arm"), "\"" + std::string(to_name(cp.lever_arm)) + "\"");
  EXPECT_EQ(std::stod(default_of("integration", "dt_factor")), ip.dt_factor);
  EXPECT_EQ(std::stod(default_of("integration", "skin")), ip.skin);
  EXPECT_EQ(std::stoll(default_of("integration", "threads")), ip.threads);
  EXPECT_EQ(std::stoll(default_of("integration", "domain_grains")), ip.domain_grains);
  EXPECT_EQ(std::stod(default_of("cell", "mass_factor")), ip.cell_mass_factor);
  EXPECT_EQ(std::stod(default_of("cell", "wall_mass_factor")), ip.wall_mass_factor);
  EXPECT_EQ(std::stod(default_of("preparation", "mu")), pp.mu_prep);
  EXPECT_EQ(std::stod(default_of("preparation", "pressure")), pp.pressure);
  EXPECT_EQ(std::stod(default_of("preparation", "tol_force")), pp.tol.force);
  EXPECT_EQ(std::stoll(default_of("preparation", "max_steps")), static_cast<long long>(pp.max_steps));
  EXPECT_EQ(std::stoll(default_of("preparation", "check_every")), static_cast<long long>(pp.check_every));
  EXPECT_EQ(std::stod(default_of("preparation", "phi_gas")), kGasSolidFractionDefault);
  EXPECT_EQ(std::stoll(default_of("sample", "n")), kGasGrainsDefault);
  EXPECT_EQ(std::stod(default_of("stage", "gamma")), st.gamma);
  EXPECT_EQ(std::stod(default_of("stage", "dq")), st.dq);
  EXPECT_EQ(std::stod(default_of("stage", "q_max")), st.q_max);
  EXPECT_EQ(std::stod(default_of("stage", "q_min")), st.q_min);
  EXPECT_EQ(std::stod(default_of("stage", "f0")), st.f0);
  EXPECT_EQ(std::stoll(default_of("stage", "max_events")), st.max_events);
  EXPECT_EQ(default_of("stage", "status_changes"), "\"" + std::string(to_name(st.status_changes)) + "\"");
  EXPECT_EQ(default_of("stage", "stress_measure"), "\"" + std::string(to_name(st.stress_measure)) + "\"");
}

// A key's allowed range in the docs is the library constant's text, and the
// library's own validate() refuses what the study file refuses.
TEST(StudyParams, RangesAreTheLibraryConstants) {
  const auto allowed_of = [](const std::string& section, const std::string& name) {
    for (const KeyInfo& k : study_keys()) {
      if (k.section == section && k.name == name) return k.allowed;
    }
    return std::string("missing");
  };
  EXPECT_EQ(allowed_of("contact", "mu"), ContactParams::kMu.text());
  EXPECT_EQ(allowed_of("preparation", "mu"), PreparationParams::kMu.text());
  EXPECT_EQ(allowed_of("integration", "threads"), IntegrationParams::kThreads.text());
  EXPECT_EQ(allowed_of("stage", "gamma"), StageSpec::kGamma.text());
  EXPECT_EQ(allowed_of("stage", "tol_force"), EquilibriumTolerances::kTolerance.text());

  // The same bound in both layers: mu = 100 passes both, just above fails both.
  const double above = std::nextafter(100.0, 200.0);
  EXPECT_NO_THROW(parse_study("[contact]\nmu = 100.0\n"));
  EXPECT_THROW(parse_study("[contact]\nmu = 100.00000000000001\n"), ConfigError);
  ContactParams c;
  c.mu = 100.0;
  EXPECT_NO_THROW(c.validate());
  c.mu = above;
  EXPECT_THROW(c.validate(), ParameterError);
  PreparationParams pp;
  pp.mu_prep = above;
  EXPECT_THROW(pp.validate(), ParameterError);
  StageSpec st;
  st.gamma = 1.5;
  EXPECT_THROW(st.validate("stage.1"), ParameterError);
  EXPECT_THROW(parse_study("[[stage]]\nkind = \"src\"\ngamma = 1.5\n"), ConfigError);
}

TEST(StudyParams, MapsTheDimensionlessKeysToTheLibrary) {
  const Study s = parse_study(
      "[contact]\nkappa = 1e5\nkt_ratio = 0.5\nmu = 0.25\nlever_arm = \"contact_point\"\n"
      "[preparation]\npressure = 2.0\nmu = 0.1\n"
      "[[stage]]\nkind = \"static\"\ndq = -0.01\nq_min = 0.2\nstatus_changes = \"events\"\n");
  const ContactParams c = contact_params(s);
  EXPECT_EQ(c.kn, 2e5);  // K_N = kappa P
  EXPECT_EQ(c.kt, 1e5);  // K_T = kt_ratio K_N
  EXPECT_EQ(c.mu, 0.25);
  EXPECT_EQ(c.lever_arm, LeverArm::contact_point);
  EXPECT_EQ(contact_params(s, s.preparation.mu_prep).mu, 0.1);
  EXPECT_EQ(preparation_params(s).mu_test, 0.25);
  const StageSpec st = stage_spec(s, 0);
  EXPECT_EQ(st.pressure, 2.0);
  EXPECT_EQ(st.kind, StageKind::static_method);
  EXPECT_EQ(st.q_end(), 0.2);  // unloading: q_min
  EXPECT_EQ(st.status_changes, StatusChanges::events);
}

TEST(StudyParams, ModelAttributesRoundTrip) {
  const Study s = parse_study(
      "[sample]\nseed = 77\n[contact]\nkappa = 3e3\nkt_ratio = 0.5\nmu = 0.3\nzeta = 0.2\n"
      "lever_arm = \"contact_point\"\nwall_mu = 0.1\n[preparation]\npressure = 1.5\nmu = 0.05\n"
      "[integration]\ndt_factor = 0.01\n");
  const Attributes a = model_attributes(s, 1.25e-3);
  EXPECT_EQ(std::get<double>(a.at("dt")), 1.25e-3);
  const Study back = model_from_attributes(a);
  EXPECT_EQ(contact_params(back), contact_params(s));
  EXPECT_EQ(back.preparation.pressure, 1.5);
  EXPECT_EQ(back.preparation.mu_prep, 0.05);
  EXPECT_EQ(back.integration.dt_factor, 0.01);
  EXPECT_EQ(back.sample.seed, 77);
  // A file without attributes: the defaults.
  EXPECT_EQ(contact_params(model_from_attributes({})), ContactParams{});
}

}  // namespace
}  // namespace grains::io
