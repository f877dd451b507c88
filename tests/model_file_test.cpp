// The gpmpc.gp/1 model file: exact round trips and a message naming the field for every
// malformed file.

#include "gpmpc/gp/model_file.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace gpmpc {
namespace {

using json = nlohmann::json;

// Bitwise equality: distinguishes -0.0 from 0.0 and would catch a last-bit difference that
// EXPECT_DOUBLE_EQ (4 ulp) forgives.
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

template <typename A, typename B>
bool same_bits(const Eigen::DenseBase<A>& a, const Eigen::DenseBase<B>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (Index i = 0; i < a.rows(); ++i)
    for (Index j = 0; j < a.cols(); ++j)
      if (!same_bits(a(i, j), b(i, j))) return false;
  return true;
}

GpOutput random_output(std::mt19937& rng, Index n, Index d, SeArdHyperparameters hyper) {
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  RowMatrixX<double> x(n, d);
  VectorXd z(n);
  for (Index t = 0; t < n; ++t) {
    for (Index k = 0; k < d; ++k) x(t, k) = u(rng);
    z[t] = std::sin(x(t, 0)) + 0.1 * u(rng);
  }
  return GpOutput(std::move(hyper), std::move(x), std::move(z));
}

SeArdHyperparameters hyper(double signal, std::vector<double> ell, double noise) {
  SeArdHyperparameters h;
  h.signal_std = signal;
  h.lengthscales = Eigen::Map<const VectorXd>(ell.data(), static_cast<Index>(ell.size()));
  h.noise_std = noise;
  return h;
}

// Three outputs with dictionaries of 7, 1 and 12 points in R³, with doubles that have no short
// decimal form or sit at the ends of the range planted in hyperparameters, inputs and targets.
GpModel awkward_model() {
  std::mt19937 rng(42);
  std::vector<GpOutput> outs;

  GpOutput a = random_output(rng, 7, 3, hyper(1.0 / 3.0, {0.1 + 0.2, 2.0 / 3.0, 1e-3}, 0.1));
  RowMatrixX<double> xa = a.inputs();
  VectorXd za = a.targets();
  xa(0, 0) = 1e-300;
  xa(1, 1) = -0.0;
  xa(2, 2) = 0.1 + 0.2;
  xa(3, 0) = std::numeric_limits<double>::denorm_min();
  za[0] = 1.0 / 3.0;
  za[1] = -0.0;
  za[2] = 1e-300;
  // The largest double as an input (its kernel values underflow to 0, harmlessly); as a
  // target it would make β = K⁻¹Z overflow, which the loader refuses.
  xa(4, 1) = std::numeric_limits<double>::max();
  za[3] = 1e300;
  za[4] = -std::numeric_limits<double>::min();
  outs.emplace_back(a.hyperparameters(), xa, za);

  outs.push_back(random_output(rng, 1, 3, hyper(2.0, {1.0, 1.0, 1.0}, 0.0)));
  outs.push_back(random_output(rng, 12, 3, hyper(0.7, {std::sqrt(2.0), M_PI, 1e10}, 1e-6)));
  return GpModel(std::move(outs));
}

std::string temp_path(const std::string& name) {
  return ::testing::TempDir() + "gpmpc_model_file_test_" + std::to_string(::getpid()) + "_" + name;
}

void write_file(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

TEST(ModelFile, SaveLoadSaveIsByteIdentical) {
  const GpModel model = awkward_model();
  const std::string first = to_json(model);
  const std::string second = to_json(from_json(first));
  EXPECT_EQ(first, second);

  const std::string path = temp_path("roundtrip.json");
  save_model(model, path);
  const GpModel loaded = load_model(path);
  const std::string path2 = temp_path("roundtrip2.json");
  save_model(loaded, path2);
  std::ifstream f1(path, std::ios::binary), f2(path2, std::ios::binary);
  std::stringstream s1, s2;
  s1 << f1.rdbuf();
  s2 << f2.rdbuf();
  EXPECT_EQ(s1.str(), first);
  EXPECT_EQ(s1.str(), s2.str());
  std::remove(path.c_str());
  std::remove(path2.c_str());
}

TEST(ModelFile, EveryDoubleSurvivesBitwise) {
  const GpModel model = awkward_model();
  const GpModel loaded = from_json(to_json(model));
  ASSERT_EQ(loaded.output_dim(), model.output_dim());
  ASSERT_EQ(loaded.input_dim(), model.input_dim());
  for (Index i = 0; i < model.output_dim(); ++i) {
    const GpOutput& a = model.output(i);
    const GpOutput& b = loaded.output(i);
    SCOPED_TRACE("output " + std::to_string(i));
    EXPECT_TRUE(same_bits(a.hyperparameters().signal_std, b.hyperparameters().signal_std));
    EXPECT_TRUE(same_bits(a.hyperparameters().noise_std, b.hyperparameters().noise_std));
    EXPECT_TRUE(same_bits(a.hyperparameters().lengthscales, b.hyperparameters().lengthscales));
    EXPECT_TRUE(same_bits(a.inputs(), b.inputs()));
    EXPECT_TRUE(same_bits(a.targets(), b.targets()));
  }
  // The awkward values themselves, sign of zero included.
  EXPECT_TRUE(same_bits(loaded.output(0).targets()[1], -0.0));
  EXPECT_TRUE(same_bits(loaded.output(0).inputs()(1, 1), -0.0));
  EXPECT_TRUE(
      same_bits(loaded.output(0).inputs()(3, 0), std::numeric_limits<double>::denorm_min()));
  EXPECT_TRUE(same_bits(loaded.output(0).targets()[3], 1e300));
  EXPECT_TRUE(same_bits(loaded.output(0).inputs()(4, 1), std::numeric_limits<double>::max()));
}

TEST(ModelFile, ReloadedModelPredictsBitwiseEqual) {
  const GpModel model = awkward_model();
  const GpModel loaded = from_json(to_json(model));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int k = 0; k < 20; ++k) {
    const Eigen::Vector3d w(u(rng), u(rng), u(rng));
    for (Index i = 0; i < model.output_dim(); ++i) {
      const GpOutput& a = model.output(i);
      const GpOutput& b = loaded.output(i);
      EXPECT_TRUE(same_bits(a.mean(w), b.mean(w)));
      EXPECT_TRUE(same_bits(a.variance(w, Noise::exclude), b.variance(w, Noise::exclude)));
      EXPECT_TRUE(same_bits(a.variance(w, Noise::include), b.variance(w, Noise::include)));
    }
  }
  for (Index i = 0; i < model.output_dim(); ++i) {
    EXPECT_TRUE(same_bits(model.output(i).beta(), loaded.output(i).beta()));
    EXPECT_TRUE(same_bits(model.output(i).cholesky_lower(), loaded.output(i).cholesky_lower()));
  }
}

TEST(ModelFile, LayoutIsTheDocumentedOne) {
  const json j = json::parse(to_json(awkward_model()));
  EXPECT_EQ(j.at("format"), "gpmpc.gp/1");
  EXPECT_EQ(j.at("input_dim"), 3);
  ASSERT_EQ(j.at("outputs").size(), 3u);
  const json& o = j.at("outputs")[2];
  EXPECT_EQ(o.at("kernel"), "se_ard");
  EXPECT_EQ(o.at("lengthscales").size(), 3u);
  EXPECT_EQ(o.at("inputs").size(), 12u);
  EXPECT_EQ(o.at("inputs")[0].size(), 3u);
  EXPECT_EQ(o.at("targets").size(), 12u);
  EXPECT_EQ(o.at("signal_std").get<double>(), 0.7);
}

TEST(ModelFile, EmptyDictionaryIsThePrior) {
  std::vector<GpOutput> outs;
  outs.emplace_back(hyper(1.5, {0.5, 2.0}, 0.25), RowMatrixX<double>(0, 2), VectorXd(0));
  const GpModel model(std::move(outs));
  const std::string text = to_json(model);
  EXPECT_NE(text.find("\"inputs\": []"), std::string::npos) << text;
  EXPECT_NE(text.find("\"targets\": []"), std::string::npos) << text;
  const GpModel loaded = from_json(text);
  EXPECT_EQ(to_json(loaded), text);
  ASSERT_EQ(loaded.output(0).size(), 0);
  EXPECT_EQ(loaded.output(0).input_dim(), 2);
  const Eigen::Vector2d w(0.3, -1.0);
  EXPECT_EQ(loaded.output(0).mean(w), 0.0);
  EXPECT_EQ(loaded.output(0).variance(w, Noise::exclude), 1.5 * 1.5);
  EXPECT_EQ(loaded.output(0).variance(w, Noise::include), 1.5 * 1.5 + 0.25 * 0.25);
}

TEST(ModelFile, IntegerNumbersAndExtraFieldsAreAccepted) {
  const std::string text = R"({
    "format": "gpmpc.gp/1", "input_dim": 2, "description": "written by hand",
    "outputs": [{"kernel": "se_ard", "name": "y", "signal_std": 1, "lengthscales": [2, 0.5],
                 "noise_std": 0, "inputs": [[0, 1], [1, -2]], "targets": [3, -1],
                 "comment": "fields we do not know are ignored"}]})";
  const GpModel model = from_json(text);
  const auto& h = model.output(0).hyperparameters();
  EXPECT_EQ(h.signal_std, 1.0);
  EXPECT_EQ(h.noise_std, 0.0);
  EXPECT_EQ(h.lengthscales[0], 2.0);
  EXPECT_EQ(model.output(0).inputs()(1, 1), -2.0);
  EXPECT_EQ(model.output(0).targets()[0], 3.0);
  // Written back as doubles, and stable from then on.
  const std::string saved = to_json(model);
  EXPECT_NE(saved.find("\"signal_std\": 1.0,"), std::string::npos) << saved;
  EXPECT_EQ(to_json(from_json(saved)), saved);
}

TEST(ModelFile, ModelWithoutOutputsCannotBeSaved) {
  EXPECT_THROW(to_json(GpModel()), std::invalid_argument);
}

// A valid two-output document, D = 3, output 1 with two dictionary points.
json valid_document() {
  return json::parse(R"({
    "format": "gpmpc.gp/1", "input_dim": 3,
    "outputs": [
      {"kernel": "se_ard", "signal_std": 1.0, "lengthscales": [1.0, 2.0, 3.0], "noise_std": 0.1,
       "inputs": [[0.0, 0.0, 0.0]], "targets": [1.0]},
      {"kernel": "se_ard", "signal_std": 2.0, "lengthscales": [1.0, 1.0, 1.0], "noise_std": 0.1,
       "inputs": [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "targets": [1.0, 2.0]}
    ]})");
}

struct Malformed {
  const char* name;
  std::function<void(json&)> mutate;
  std::vector<std::string> expected;  // every one must appear in the message
};

std::string message_of(const std::string& text) {
  try {
    from_json(text);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST(ModelFile, ValidDocumentLoads) { EXPECT_NO_THROW(from_json(valid_document().dump())); }

TEST(ModelFile, MalformedFilesNameTheFieldAndOutput) {
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<Malformed> cases = {
      {"missing format", [](json& j) { j.erase("format"); }, {"format: missing field"}},
      {"unknown format",
       [](json& j) { j["format"] = "gpmpc.gp/2"; },
       {"format: unsupported format \"gpmpc.gp/2\""}},
      {"format not a string",
       [](json& j) { j["format"] = 1; },
       {"format: expected a string, got number"}},
      {"missing input_dim", [](json& j) { j.erase("input_dim"); }, {"input_dim: missing field"}},
      {"input_dim zero",
       [](json& j) { j["input_dim"] = 0; },
       {"input_dim: expected a positive integer"}},
      {"input_dim fractional",
       [](json& j) { j["input_dim"] = 2.5; },
       {"input_dim: expected a positive integer, got 2.5"}},
      {"missing outputs", [](json& j) { j.erase("outputs"); }, {"outputs: missing field"}},
      {"outputs not an array",
       [](json& j) { j["outputs"] = json::object(); },
       {"outputs: expected an array, got object"}},
      {"empty outputs", [](json& j) { j["outputs"] = json::array(); }, {"outputs: empty"}},
      {"output not an object",
       [](json& j) { j["outputs"][1] = 3; },
       {"outputs[1]: expected an object, got number"}},
      {"missing kernel",
       [](json& j) { j["outputs"][1].erase("kernel"); },
       {"outputs[1].kernel: missing field"}},
      {"unknown kernel",
       [](json& j) { j["outputs"][1]["kernel"] = "matern52"; },
       {"outputs[1].kernel: unknown kernel \"matern52\""}},
      {"missing signal_std",
       [](json& j) { j["outputs"][1].erase("signal_std"); },
       {"outputs[1].signal_std: missing field"}},
      {"signal_std string",
       [](json& j) { j["outputs"][1]["signal_std"] = "NaN"; },
       {"outputs[1].signal_std: expected a number, got string"}},
      {"signal_std null",
       [](json& j) { j["outputs"][0]["signal_std"] = nullptr; },
       {"outputs[0].signal_std: expected a number, got null"}},
      {"signal_std zero",
       [](json& j) { j["outputs"][1]["signal_std"] = 0.0; },
       {"outputs[1].signal_std: must be > 0"}},
      {"signal_std negative",
       [](json& j) { j["outputs"][1]["signal_std"] = -1; },
       {"outputs[1].signal_std: must be > 0, got -1"}},
      {"signal_std infinite",
       [inf](json& j) { j["outputs"][1]["signal_std"] = inf; },
       {"outputs[1].signal_std"}},  // nlohmann writes inf as null
      {"missing lengthscales",
       [](json& j) { j["outputs"][1].erase("lengthscales"); },
       {"outputs[1].lengthscales: missing field"}},
      {"lengthscales too short",
       [](json& j) {
         j["outputs"][1]["lengthscales"] = {1.0, 2.0};
       },
       {"outputs[1].lengthscales: expected 3 values (input_dim), got 2"}},
      {"lengthscales not an array",
       [](json& j) { j["outputs"][1]["lengthscales"] = 1.0; },
       {"outputs[1].lengthscales: expected an array, got number"}},
      {"lengthscale zero",
       [](json& j) { j["outputs"][1]["lengthscales"][2] = 0; },
       {"outputs[1].lengthscales[2]: must be > 0, got 0"}},
      {"lengthscale negative",
       [](json& j) { j["outputs"][0]["lengthscales"][0] = -0.5; },
       {"outputs[0].lengthscales[0]: must be > 0, got -0.5"}},
      {"lengthscale string",
       [](json& j) { j["outputs"][1]["lengthscales"][1] = "1"; },
       {"outputs[1].lengthscales[1]: expected a number, got string"}},
      {"missing noise_std",
       [](json& j) { j["outputs"][1].erase("noise_std"); },
       {"outputs[1].noise_std: missing field"}},
      {"noise_std negative",
       [](json& j) { j["outputs"][1]["noise_std"] = -0.1; },
       {"outputs[1].noise_std: must be >= 0, got -0.1"}},
      {"noise_std boolean",
       [](json& j) { j["outputs"][1]["noise_std"] = true; },
       {"outputs[1].noise_std: expected a number, got boolean"}},
      {"missing inputs",
       [](json& j) { j["outputs"][1].erase("inputs"); },
       {"outputs[1].inputs: missing field"}},
      {"inputs row too long",
       [](json& j) { j["outputs"][1]["inputs"][1].push_back(4.0); },
       {"outputs[1].inputs[1]: expected 3 values (input_dim), got 4"}},
      {"inputs row not an array",
       [](json& j) { j["outputs"][1]["inputs"][0] = 0.0; },
       {"outputs[1].inputs[0]: expected an array, got number"}},
      {"inputs entry string",
       [](json& j) { j["outputs"][1]["inputs"][1][2] = "Inf"; },
       {"outputs[1].inputs[1][2]: expected a number, got string"}},
      {"missing targets",
       [](json& j) { j["outputs"][1].erase("targets"); },
       {"outputs[1].targets: missing field"}},
      {"targets too short",
       [](json& j) { j["outputs"][1]["targets"].erase(1); },
       {"outputs[1].targets: expected 2 values (one per row of inputs), got 1"}},
      {"target null",
       [](json& j) { j["outputs"][1]["targets"][0] = nullptr; },
       {"outputs[1].targets[0]: expected a number, got null"}},
      {"name not a string",
       [](json& j) { j["outputs"][1]["name"] = 5; },
       {"outputs[1].name: expected a string, got number"}},
      {"prior_mean string",
       [](json& j) { j["outputs"][1]["prior_mean"] = "0"; },
       {"outputs[1].prior_mean: expected a number, got string"}},
      {"prior_mean null",
       [](json& j) { j["outputs"][0]["prior_mean"] = nullptr; },
       {"outputs[0].prior_mean: expected a number, got null"}},
      {"output_scale zero",
       [](json& j) { j["outputs"][1]["output_scale"] = 0.0; },
       {"outputs[1].output_scale: must be > 0, got 0.0"}},
      {"output_scale negative",
       [](json& j) { j["outputs"][1]["output_scale"] = -2; },
       {"outputs[1].output_scale: must be > 0, got -2"}},
      {"output_scale boolean",
       [](json& j) { j["outputs"][0]["output_scale"] = false; },
       {"outputs[0].output_scale: expected a number, got boolean"}},
      {"output_scale whose variances overflow",
       [](json& j) { j["outputs"][1]["output_scale"] = 1e154; },
       {"outputs[1].output_scale: output_scale^2 * (signal_std^2 + noise_std^2) overflows a "
        "double, got 1e+154"}},
      {"repeated inputs without noise",
       [](json& j) {
         j["outputs"][1]["noise_std"] = 0;
         j["outputs"][1]["inputs"][1] = {0.0, 0.0, 0.0};
       },
       {"outputs[1]: ", "not positive definite"}},
  };
  for (const Malformed& c : cases) {
    json j = valid_document();
    c.mutate(j);
    const std::string message = message_of(j.dump());
    for (const std::string& part : c.expected)
      EXPECT_NE(message.find(part), std::string::npos)
          << c.name << ": message \"" << message << "\" lacks \"" << part << "\"";
  }
}

// ---------------------------------------------------------------------------------------------
// The optional prior mean and output scale (z = m + s·g).

// awkward_model() with a prior mean and scale on outputs 0 and 2 (awkward values again: no
// short decimal form, -0.0) and none on output 1.
GpModel scaled_awkward_model() {
  const GpModel plain = awkward_model();
  const std::vector<OutputScaling> scalings = {
      {0.1 + 0.2, 1.0 / 3.0}, {0.0, 1.0}, {-0.0, std::sqrt(2.0) * 1e5}};
  std::vector<GpOutput> outs;
  for (Index i = 0; i < plain.output_dim(); ++i) {
    const GpOutput& o = plain.output(i);
    outs.emplace_back(o.hyperparameters(), o.inputs(), o.targets(), scalings[std::size_t(i)]);
  }
  return GpModel(std::move(outs));
}

TEST(ModelFile, PriorMeanAndScaleRoundTripByteIdenticalAndBitwise) {
  const GpModel model = scaled_awkward_model();
  const std::string first = to_json(model);
  const GpModel loaded = from_json(first);
  EXPECT_EQ(to_json(loaded), first);
  for (Index i = 0; i < model.output_dim(); ++i) {
    SCOPED_TRACE("output " + std::to_string(i));
    EXPECT_TRUE(same_bits(loaded.output(i).prior_mean(), model.output(i).prior_mean()));
    EXPECT_TRUE(same_bits(loaded.output(i).output_scale(), model.output(i).output_scale()));
    const Eigen::Vector3d w(0.4, -0.3, 1.1);
    EXPECT_TRUE(same_bits(loaded.output(i).mean(w), model.output(i).mean(w)));
    EXPECT_TRUE(same_bits(loaded.output(i).variance(w, Noise::include),
                          model.output(i).variance(w, Noise::include)));
  }
  // Written after noise_std, only where they differ from the defaults (0 and 1): output 1 has
  // neither, output 2 keeps the sign of its zero prior mean.
  const json j = json::parse(first);
  EXPECT_EQ(j["outputs"][0]["prior_mean"].get<double>(), 0.1 + 0.2);
  EXPECT_EQ(j["outputs"][0]["output_scale"].get<double>(), 1.0 / 3.0);
  EXPECT_FALSE(j["outputs"][1].contains("prior_mean"));
  EXPECT_FALSE(j["outputs"][1].contains("output_scale"));
  EXPECT_TRUE(std::signbit(j["outputs"][2]["prior_mean"].get<double>()));
  EXPECT_NE(first.find("      \"noise_std\": 0.1,\n      \"prior_mean\": 0.30000000000000004,\n"
                       "      \"output_scale\": 0.3333333333333333,\n      \"inputs\": [\n"),
            std::string::npos)
      << first;
}

// A file without the fields is the model it always was: loaded with m = 0, s = 1 and written
// back byte for byte, with no new field in it.
TEST(ModelFile, FilesWithoutPriorMeanOrScaleAreUnchanged) {
  const std::string text = to_json(awkward_model());
  EXPECT_EQ(text.find("prior_mean"), std::string::npos);
  EXPECT_EQ(text.find("output_scale"), std::string::npos);
  const GpModel loaded = from_json(text);
  for (Index i = 0; i < loaded.output_dim(); ++i) {
    EXPECT_TRUE(same_bits(loaded.output(i).prior_mean(), 0.0));
    EXPECT_TRUE(same_bits(loaded.output(i).output_scale(), 1.0));
  }
  EXPECT_EQ(to_json(loaded), text);
  // A file that spells out the defaults loads as the same model; its canonical form (what
  // to_json writes) leaves them out.
  json j = json::parse(text);
  for (auto& o : j["outputs"]) {
    o["prior_mean"] = 0;
    o["output_scale"] = 1;
  }
  EXPECT_EQ(to_json(from_json(j.dump())), text);
}

TEST(ModelFile, PriorMeanAndScaleApplyToTheLoadedModel) {
  json j = valid_document();
  j["outputs"][1]["prior_mean"] = 10;
  j["outputs"][1]["output_scale"] = 0.5;
  const GpModel scaled = from_json(j.dump());
  const GpModel plain = from_json(valid_document().dump());
  const Eigen::Vector3d w(0.2, 0.7, -0.1);
  EXPECT_EQ(scaled.output(1).mean(w), 10 + 0.5 * plain.output(1).mean(w));
  EXPECT_EQ(scaled.output(1).variance(w), 0.25 * plain.output(1).variance(w));
  EXPECT_EQ(scaled.output(0).mean(w), plain.output(0).mean(w));
}

TEST(ModelFile, TopLevelMustBeAnObject) {
  EXPECT_NE(message_of("[1, 2]").find("expected a JSON object at the top level, got array"),
            std::string::npos);
}

// JSON has no NaN or Inf literal; a literal beyond the double range is where a non-finite
// number could sneak in, and it must be reported with its field like any other bad value.
TEST(ModelFile, OverflowingLiteralsAreNotFinite) {
  std::string text = valid_document().dump();
  const std::string needle = "\"noise_std\":0.1";
  text.replace(text.rfind(needle), needle.size(), "\"noise_std\":1e400");
  EXPECT_NE(message_of(text).find("outputs[1].noise_std: must be finite, got 1e400"),
            std::string::npos)
      << message_of(text);
  text = valid_document().dump();
  text.replace(text.find("[1.0]"), 5, "[-1e999]");
  EXPECT_NE(message_of(text).find("outputs[0].targets[0]: must be finite, got -1e999"),
            std::string::npos)
      << message_of(text);
}

// Fuzz findings (fuzz/regressions/model_file/): finite numbers whose model is not. Both files
// loaded and predicted NaN before the reader checked the factorisation.
TEST(ModelFile, FuzzFindingsOverflowingModelsAreRefused) {
  const auto one_output = [](const std::string& signal, const std::string& noise,
                             const std::string& inputs, const std::string& targets) {
    return "{\"format\": \"gpmpc.gp/1\", \"input_dim\": 1, \"outputs\": [{\"kernel\": "
           "\"se_ard\", \"signal_std\": " +
           signal + ", \"lengthscales\": [1], \"noise_std\": " + noise + ", \"inputs\": " + inputs +
           ", \"targets\": " + targets + "}]}";
  };
  // signal-std-square-overflows.json: σg = 1e200 is finite, σg² is not.
  EXPECT_EQ(message_of(one_output("1e200", "0.1", "[[0], [0.5]]", "[1, 2]")),
            "outputs[0].signal_std: its square overflows a double, got 1e+200");
  EXPECT_NO_THROW(from_json(one_output("1e150", "0.1", "[[0], [0.5]]", "[1, 2]")));
  EXPECT_EQ(message_of(one_output("1", "1e160", "[[0], [0.5]]", "[1, 2]")),
            "outputs[0].noise_std: signal_std^2 + noise_std^2 overflows a double, got 1e+160");
  // beta-overflows.json: targets ±1e300 over a K with condition number ~1e8: β = K⁻¹Z = ±inf.
  const std::string beta = message_of(one_output("1", "1e-8", "[[0], [1e-4]]", "[1e300, -1e300]"));
  EXPECT_EQ(beta.rfind("outputs[0]: the factorisation of the Gram matrix K", 0), 0u) << beta;
  EXPECT_NO_THROW(from_json(one_output("1", "1e-8", "[[0], [1e-4]]", "[1, -1]")));
}

// 40 points in [0, 1] at ℓ = 1 with σv = 1e-6 σg: cond(K) ≈ 40/1e-12, beyond what double
// precision resolves; refused with the noise floor that brings it under the limit, at which
// the model loads.
TEST(ModelFile, IllConditionedGramMatricesAreRefusedWithANoiseFloor) {
  const auto dense = [](double noise_std) {
    std::string inputs = "[", targets = "[";
    for (int t = 0; t < 40; ++t) {
      inputs += (t ? ", [" : "[") + std::to_string(t / 39.0) + "]";
      targets += (t ? ", " : "") + std::to_string(std::sin(3.0 * t / 39.0));
    }
    return "{\"format\": \"gpmpc.gp/1\", \"input_dim\": 1, \"outputs\": [{\"kernel\": "
           "\"se_ard\", \"signal_std\": 1, \"lengthscales\": [1], \"noise_std\": " +
           nlohmann::json(noise_std).dump() + ", \"inputs\": " + inputs +
           "], \"targets\": " + targets + "]}]}";
  };
  const std::string message = message_of(dense(1e-6));
  EXPECT_EQ(message.rfind("outputs[0]: the Gram matrix K + noise_std^2 I has cond(K) = ", 0), 0u)
      << message;
  const std::string floor_text = "raise noise_std to at least ";
  const std::size_t at = message.find(floor_text);
  ASSERT_NE(at, std::string::npos) << message;
  const double floor = std::stod(message.substr(at + floor_text.size()));
  const GpModel loaded = from_json(dense(floor));
  EXPECT_LE(loaded.output(0).gram_condition(), kMaxGramCondition);
  EXPECT_GT(loaded.output(0).gram_condition(), 1e-3 * kMaxGramCondition);  // not far below
}

TEST(ModelFile, InvalidJsonSaysWhere) {
  // The stray second comma is byte 42 (1-based), column 17 of line 2.
  const std::string text = "{\"format\": \"gpmpc.gp/1\",\n \"input_dim\": 3,,\n}";
  const std::string message = message_of(text);
  EXPECT_EQ(message.rfind("invalid JSON at line 2, column 17, byte 42: ", 0), 0u) << message;
  EXPECT_EQ(message.find("json.exception"), std::string::npos) << message;
  EXPECT_NE(message_of("").find("invalid JSON"), std::string::npos);
  // The reader says which field it was in.
  const std::string nested = "{\"outputs\": [{}, {\"lengthscales\": [1, 2, ]}]}";
  EXPECT_NE(message_of(nested).find("(in outputs[1].lengthscales[2])"), std::string::npos)
      << message_of(nested);
  EXPECT_NE(message_of("{} trailing").find("invalid JSON"), std::string::npos);
  EXPECT_NE(message_of("{\"a\": NaN}").find("invalid JSON"), std::string::npos);
}

TEST(ModelFile, LoadPrefixesThePath) {
  const std::string path = temp_path("malformed.json");
  json j = valid_document();
  j["outputs"][1]["lengthscales"] = {1.0, 2.0};
  write_file(path, j.dump());
  try {
    load_model(path);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()),
              path + ": outputs[1].lengthscales: expected 3 values (input_dim), got 2");
  }
  std::remove(path.c_str());
}

TEST(ModelFile, MissingOrUnwritablePathIsARuntimeError) {
  const std::string missing = temp_path("does_not_exist.json");
  try {
    load_model(missing);
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_model(::testing::TempDir()), std::runtime_error);  // a directory
  EXPECT_THROW(save_model(awkward_model(), temp_path("no/such/dir/model.json")),
               std::runtime_error);
}

}  // namespace
}  // namespace gpmpc
