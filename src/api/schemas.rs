//! Hand-written OpenAPI schemas where the derived ones would be looser than what the
//! handlers accept (key patterns of label maps, item patterns of id lists, name-or-id), so
//! the document says exactly what is valid.

use utoipa::openapi::schema::{
    AdditionalProperties, ArrayBuilder, ObjectBuilder, OneOfBuilder, Schema, SchemaType, Type,
};
use utoipa::openapi::RefOr;

/// Scenario names, subject codes, device names.
pub const NAME: &str = "^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$";
/// Session ids.
pub const UUID: &str = "^[0-9a-fA-F]{8}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{12}$";
/// Session ids a job body may list (1000 ids are ~40 KiB of the 64 KiB body limit).
pub const MAX_IDS: usize = 1000;
/// Label keys.
pub const LABEL_KEY: &str = "^[A-Za-z0-9][A-Za-z0-9_.:-]{0,63}$";
/// One-line text without control characters, line separators or bidirectional controls
/// (label values, annotations): `crate::labels::check_value`. `NewAnnotation` repeats it.
pub const LINE: &str = "^[^\\x00-\\x1f\\x7f-\\x9f\\u2028\\u2029\\u202a-\\u202e\\u2066-\\u2069]{1,200}$";

fn string(pattern: &str) -> ObjectBuilder {
    ObjectBuilder::new().schema_type(Type::String).pattern(Some(pattern))
}

/// `labels`: up to 32 string labels, keys and values as the handlers check them.
pub fn labels() -> Schema {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property_names(Some(string(LABEL_KEY)))
        .additional_properties(Some(AdditionalProperties::RefOr(RefOr::T(Schema::Object(
            string(LINE).build(),
        )))))
        .max_properties(Some(32))
        .description(Some("Free labels (`grasp`: top | side also steers the emulated reach)"))
        .into()
}

/// A scenario or subject by id (a number) or by name / code (a string).
pub fn entity_ref() -> Schema {
    OneOfBuilder::new()
        .item(
            ObjectBuilder::new().schema_type(Type::Integer).format(Some(
                utoipa::openapi::SchemaFormat::KnownFormat(utoipa::openapi::KnownFormat::Int64),
            )),
        )
        .item(string(NAME))
        .description(Some("An id (number) or a name / code (string)"))
        .into()
}

/// A list of device names.
pub fn device_set() -> Schema {
    ArrayBuilder::new().items(string(NAME)).max_items(Some(32)).into()
}

/// A list of device names, or null (unchanged).
pub fn device_set_opt() -> Schema {
    ArrayBuilder::new()
        .schema_type(SchemaType::from_iter([Type::Array, Type::Null]))
        .items(string(NAME))
        .max_items(Some(32))
        .into()
}

/// A non-empty list of session ids (at most 1000: the body limit is 64 KiB).
pub fn session_ids() -> Schema {
    ArrayBuilder::new().items(string(UUID)).min_items(Some(1)).max_items(Some(MAX_IDS)).into()
}

/// The job kinds this build runs (from the registry).
pub fn job_kind() -> Schema {
    let names: Vec<String> = crate::jobs::Registry::builtin().kinds().map(|k| k.name().to_string()).collect();
    ObjectBuilder::new().schema_type(Type::String).enum_values(Some(names)).into()
}

/// A kind's parameters, checked by the kind at submit time (422 when wrong).
pub fn job_params() -> Schema {
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::Object, Type::Null]))
        .max_properties(Some(8))
        .description(Some(
            "The kind's own parameters, checked when the job is submitted (422 when wrong): \
             `verify` takes none; `posture` takes {model, every?, topics?, skin_model?}; \
             `trajectory` takes {model, threshold?} (model: a stored model id)",
        ))
        .into()
}
